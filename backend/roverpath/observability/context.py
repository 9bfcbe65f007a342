"""The request id and plan id of the work in hand, for log lines and problem documents.

A request id comes from the client's ``X-Request-ID`` header when it is a plausible one (1–128
characters of letters, digits and ``-_.:@``; anything else could forge log lines or smuggle
markup) and is generated otherwise. It is returned on every response, written into every
problem document, stored with a plan it created, and set again around each of that plan's jobs.
"""

from __future__ import annotations

import itertools
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar

REQUEST_ID_HEADER = "X-Request-ID"
_PLAUSIBLE = re.compile(r"[A-Za-z0-9\-_.:@]{1,128}")

request_id_var: ContextVar[str | None] = ContextVar("roverpath_request_id", default=None)
plan_id_var: ContextVar[str | None] = ContextVar("roverpath_plan_id", default=None)


class _RequestIds:
    """32 hex digits: 16 random ones drawn once per process (again in a forked child) and a
    16-digit counter. Unique across processes like a uuid4, but with no system call per
    request (under concurrent requests, the GIL hand-over around ``os.urandom`` was the single
    largest cost of a status read)."""

    def __init__(self) -> None:
        self.reset()
        os.register_at_fork(after_in_child=self.reset)

    def reset(self) -> None:
        self.prefix = os.urandom(8).hex()
        self.counter = itertools.count(1)

    def __call__(self) -> str:
        return f"{self.prefix}{next(self.counter) & 0xFFFFFFFFFFFFFFFF:016x}"


new_request_id = _RequestIds()


def accepted_request_id(value: str | None) -> str:
    """The client's request id when it is plausible, else a new one."""
    if value is not None and _PLAUSIBLE.fullmatch(value):
        return value
    return new_request_id()


def current_request_id() -> str | None:
    return request_id_var.get()


@contextmanager
def job_context(plan_id: str | None, request_id: str | None) -> Iterator[None]:
    """Log lines inside carry this plan id and request id (a worker's job)."""
    plan_token = plan_id_var.set(plan_id)
    request_token = request_id_var.set(request_id or None)
    try:
        yield
    finally:
        request_id_var.reset(request_token)
        plan_id_var.reset(plan_token)
