"""A daemon thread that calls one function every period until stopped (the lease keeper and
the reaper both run so); an exception in one call is logged and the next call goes on."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

import redis

log = logging.getLogger(__name__)


class PeriodicThread:
    def __init__(self, name: str, period_s: float, tick: Callable[[], object]) -> None:
        self._name = name
        self._period_s = period_s
        self._tick = tick
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None

    def _run(self) -> None:
        while not self._stop.wait(self._period_s):
            try:
                self._tick()
            except redis.RedisError as exc:  # Redis away for a moment: the next period
                log.warning("%s: skipped, Redis unavailable: %s", self._name, exc)
            except Exception:
                log.exception("%s: failed", self._name)
