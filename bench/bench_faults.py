"""Fault recovery figures (docs/operations.md, "Measured"): Redis restart, worker kills.

Runs the fault stack of ``tests/service/test_faults.py`` (a private persistent Redis, one
worker, the API; leases of 3 s, lost after 5 s, a sweep every second) and times, on the default
demo plan: the API's answer while Redis is down, the recovery after Redis starts again, and the
plan's end after a pool process and after a whole worker is killed mid-simulation.
``python -m bench faults``. Wall-clock figures; on a shared machine they are noisy.
"""

from __future__ import annotations

import os
import signal
import sys
import tempfile
import time
import uuid
from pathlib import Path

import httpx

TESTS = Path(__file__).resolve().parents[1] / "tests" / "service"


def main() -> None:
    sys.path.insert(0, str(TESTS))
    from service_helpers import wait_for_plan
    from test_faults import ENV, FaultStack, demo_plan, running_simulation_pid

    from roverpath.devstack import find_redis_server, free_port

    binary = find_redis_server()
    if binary is None:
        print("no redis-server found; skipped")
        return
    port, tag = free_port(), uuid.uuid4().hex[:8]
    env = {
        **os.environ,
        **ENV,
        "REDIS_URL": f"redis://127.0.0.1:{port}/0",
        "ROVERPATH_KEY_PREFIX": f"bench-faults-{tag}",
        "ROVERPATH_QUEUE": f"bench-faults-{tag}",
    }
    root = Path(tempfile.mkdtemp(prefix="roverpath-bench-faults-"))
    stack = FaultStack(binary, port, root / "redis", root, env, free_port())

    def simulating(plan_id: str) -> int:
        while (pid := running_simulation_pid(stack, plan_id)) is None:
            time.sleep(0.05)
        return pid

    try:
        stack.start_redis()
        stack.start_worker()
        stack.start_api()
        stack.wait_ready()
        with stack.client() as http:
            terrain = http.post("/api/v1/terrains/fractal", json={"demo": True}).json()

            plan_id = demo_plan(http, terrain["id"])
            simulating(plan_id)
            stack.stop_redis()
            t0 = time.monotonic()
            status = http.get(f"/api/v1/plans/{plan_id}").status_code
            answer_ms = 1000 * (time.monotonic() - t0)
            time.sleep(3.0)
            t0 = time.monotonic()
            stack.start_redis()
            up_s = time.monotonic() - t0
            while http.get(f"/api/v1/plans/{plan_id}").status_code != 200:
                time.sleep(0.05)
            api_s = time.monotonic() - t0
            ready_s = up_s + stack.wait_ready()
            done = wait_for_plan(http, plan_id, timeout_s=240)
            print(
                f"Redis down: the API answered {status} in {answer_ms:.0f} ms; started again "
                f"(after 3 s down): answering {up_s:.2f} s, API 200 {api_s:.2f} s, /readyz "
                f"200 {ready_s:.2f} s; the plan {done['status']} "
                f"{time.monotonic() - t0:.1f} s after the start"
            )

            plan_id = demo_plan(http, terrain["id"])
            os.kill(simulating(plan_id), signal.SIGKILL)
            t0 = time.monotonic()
            done = wait_for_plan(http, plan_id, timeout_s=240)
            print(
                f"pool process killed mid-simulation: plan {done['status']} "
                f"{time.monotonic() - t0:.1f} s after the kill"
            )

            stack.start_worker()
            time.sleep(3.0)
            plan_id = demo_plan(http, terrain["id"])
            simulating(plan_id)
            victim = stack.workers.pop(0)
            os.killpg(victim.pid, signal.SIGKILL)
            t0 = time.monotonic()
            victim.wait()
            while True:
                plan = http.get(f"/api/v1/plans/{plan_id}").json()
                if "queued again" in plan["progress"]["message"] or plan["status"] != "simulating":
                    break
                time.sleep(0.05)
            requeued_s = time.monotonic() - t0
            done = wait_for_plan(http, plan_id, timeout_s=240)
            print(
                f"whole worker killed mid-simulation: work queued again {requeued_s:.1f} s after "
                f"the kill, plan {done['status']} {time.monotonic() - t0:.1f} s after it"
            )
    except httpx.HTTPError as exc:
        print(f"bench_faults: {exc}")
    finally:
        stack.close()


if __name__ == "__main__":
    main()
