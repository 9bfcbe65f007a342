"""Service stacks for the tests: a Celery worker and the API over a given Redis.

:func:`launched_stack` starts a Celery worker (prefork) and the API (``roverpath serve``, as in
production: uvicorn with the limits of ``roverpath.api.server``) with the given environment on
top of the caller's, with a key prefix and queue of their own, waits until the API answers
``/readyz`` and the store holds the worker's heartbeat, and stops both (and deletes the keys)
on the way out. The session's ``stack`` fixture (conftest.py) is one such stack; tests that
need other settings (API keys, small caps) start another. ``ROVERPATH_API_KEYS`` of the
calling process is never passed on: a stack has the keys its ``env`` gives, or none.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx
from celery import Celery

from roverpath.devstack import free_port, stop_process
from roverpath.jobs.celery_app import create_celery_app
from roverpath.settings import Settings
from roverpath.store import Store


@dataclass
class ServiceStack:
    base_url: str
    redis_url: str
    key_prefix: str
    queue: str
    env: dict[str, str]
    store: Store
    celery: Celery
    worker_name: str
    logs: Path

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.base_url, timeout=30.0)


def log_tail(path: Path, lines: int = 60) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return "(no log)"


@dataclass
class LaunchedStack:
    stack: ServiceStack
    worker: subprocess.Popen[bytes]


def start_api(
    env: dict[str, str],
    log_path: Path,
    port: int,
    *,
    log_level: str = "warning",
    processes: int = 1,
) -> subprocess.Popen[bytes]:
    """``roverpath serve`` on 127.0.0.1:``port`` with ``env`` (as in production: uvicorn with
    the limits of ``roverpath.api.server``; ``--workers processes``), its output to
    ``log_path``."""
    with log_path.open("wb") as log:  # the child keeps its own copy of the descriptor
        return subprocess.Popen(
            [
                sys.executable,
                "-m",
                "roverpath.cli",
                "serve",
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--log-level",
                log_level,
                "--workers",
                str(processes),
            ],
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )


def wait_until_healthy(
    url: str, process: subprocess.Popen[bytes], log_path: Path, *, timeout_s: float = 60.0
) -> None:
    """Until ``url``/healthz answers 200; RuntimeError with the log when the process exits or
    the time runs out."""
    deadline = time.monotonic() + timeout_s
    while True:
        if process.poll() is not None:
            raise RuntimeError(f"the API exited with {process.returncode}:\n{log_tail(log_path)}")
        try:
            if httpx.get(f"{url}/healthz", timeout=2).status_code == 200:
                return
        except httpx.TransportError:
            pass
        if time.monotonic() > deadline:
            raise RuntimeError(f"the API did not answer in {timeout_s:g} s:\n{log_tail(log_path)}")
        time.sleep(0.2)


@contextmanager
def launched_stack(
    redis_url: str, logs: Path, env: dict[str, str], *, concurrency: int = 2
) -> Iterator[LaunchedStack]:
    tag = uuid.uuid4().hex[:10]
    key_prefix = f"roverpath-test-{tag}"
    queue = f"roverpath-test-{tag}"
    inherited = {k: v for k, v in os.environ.items() if k != "ROVERPATH_API_KEYS"}
    full_env = {
        **inherited,
        "REDIS_URL": redis_url,
        "ROVERPATH_KEY_PREFIX": key_prefix,
        "ROVERPATH_QUEUE": queue,
        "ROVERPATH_WORKER_HEARTBEAT_S": "1",
        "ROVERPATH_REAPER_INTERVAL_S": "2",
        "ROVERPATH_JOB_LOST_AFTER_S": "10",
        "PYTHONUNBUFFERED": "1",
        **env,
    }
    settings = Settings(
        redis_url=redis_url, key_prefix=key_prefix, queue=queue, worker_heartbeat_s=1
    )
    store = Store.from_url(redis_url, key_prefix=key_prefix)
    worker_name = f"test-{tag}@localhost"
    worker_log = (logs / "worker.log").open("wb")
    worker = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "celery",
            "-A",
            "roverpath.jobs.celery_app:app",
            "worker",
            "--pool=prefork",
            f"--concurrency={concurrency}",
            "--loglevel=info",
            f"--hostname={worker_name}",
        ],
        env=full_env,
        stdout=worker_log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    port = free_port()
    api = start_api(full_env, logs / "api.log", port)
    base_url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 90
        while True:
            for name, proc in (("worker", worker), ("api", api)):
                if proc.poll() is not None:
                    raise RuntimeError(
                        f"the {name} exited with {proc.returncode}:\n"
                        + log_tail(logs / f"{name}.log")
                    )
            try:
                # /readyz lists no worker names without a key; the store says whose heartbeat
                r = httpx.get(f"{base_url}/readyz", timeout=2)
                if r.status_code == 200 and any(
                    w.get("hostname") == worker_name for w in store.workers.live()
                ):
                    break
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError(
                    "the service did not become ready in 90 s:\n"
                    + log_tail(logs / "worker.log")
                    + "\n"
                    + log_tail(logs / "api.log")
                )
            time.sleep(0.2)
        yield LaunchedStack(
            ServiceStack(
                base_url=base_url,
                redis_url=redis_url,
                key_prefix=key_prefix,
                queue=queue,
                env=full_env,
                store=store,
                celery=create_celery_app(settings),
                worker_name=worker_name,
                logs=logs,
            ),
            worker,
        )
    finally:
        stop_process(api, wait_s=10)
        stop_process(worker, wait_s=20)
        worker_log.close()
        store.purge()
        store.close()
