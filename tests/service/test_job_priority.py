"""The processes that run jobs give way to the API (roverpath/jobs/priority.py).

Each policy is applied in a child process of its own (a process cannot raise its priority back),
and the session's real worker is checked for the default: its pool processes, which run the
jobs, under ``SCHED_BATCH`` at niceness 19; its main process, which keeps the heartbeat and the
leases, under the ordinary policy at the niceness it was started with.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
from multiprocessing.connection import Connection

import psutil
import pytest
from stack_launcher import ServiceStack

from roverpath.jobs.priority import lower_job_priority
from roverpath.settings import Settings

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="the scheduling policies are Linux's"
)


def _apply(policy: str, nice: int, out: Connection) -> None:
    applied = lower_job_priority(policy, nice)  # type: ignore[arg-type]
    out.send((applied, os.sched_getscheduler(0), os.nice(0)))


def _in_child(policy: str, nice: int) -> tuple[str, int, int]:
    ctx = multiprocessing.get_context("fork")
    receive, send = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_apply, args=(policy, nice, send))
    child.start()
    try:
        assert receive.poll(30), "the child did not answer"
        return receive.recv()  # type: ignore[no-any-return]
    finally:
        child.join(10)


@pytest.mark.parametrize(
    ("policy", "scheduler", "words"),
    [
        ("idle", os.SCHED_IDLE, "SCHED_IDLE"),
        ("batch", os.SCHED_BATCH, "SCHED_BATCH"),
        ("normal", os.SCHED_OTHER, "SCHED_OTHER"),
    ],
)
def test_each_policy_sets_its_scheduler_and_the_niceness(
    policy: str, scheduler: int, words: str
) -> None:
    base = os.nice(0)
    applied, got_scheduler, got_nice = _in_child(policy, 5)
    assert got_scheduler == scheduler
    assert got_nice == min(base + 5, 19)
    assert applied == f"{words}, nice {got_nice}"


def test_the_default_policy_is_idle_and_an_unknown_one_is_refused() -> None:
    assert (Settings().worker_cpu_policy, Settings().worker_nice) == ("batch", 19)
    with pytest.raises(ValueError, match="worker_cpu_policy"):
        Settings(worker_cpu_policy="realtime")  # type: ignore[arg-type]


def _worker_processes(stack: ServiceStack) -> tuple[psutil.Process, list[psutil.Process]]:
    flag = f"--hostname={stack.worker_name}"
    tagged = [p for p in psutil.process_iter(["cmdline"]) if flag in (p.info["cmdline"] or [])]
    pids = {p.pid for p in tagged}
    mains = [p for p in tagged if p.ppid() not in pids]
    assert len(mains) == 1, f"one main worker process expected, found {mains}"
    return mains[0], [p for p in tagged if p.ppid() == mains[0].pid]


def test_the_real_workers_jobs_run_under_sched_batch_and_its_main_process_does_not(
    stack: ServiceStack,
) -> None:
    # the session's worker runs --concurrency=2; a pool process that a test killed is replaced
    deadline = time.monotonic() + 60
    while True:
        main, pool = _worker_processes(stack)
        if len(pool) == 2 or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    assert len(pool) == 2, pool
    for process in pool:
        assert os.sched_getscheduler(process.pid) == os.SCHED_BATCH, process
        assert process.nice() == 19
    assert os.sched_getscheduler(main.pid) == os.SCHED_OTHER
    assert main.nice() == os.nice(0)
    log = (stack.logs / "worker.log").read_text(errors="replace")
    assert log.count("runs under SCHED_BATCH, nice 19") >= 2, log[-2000:]
