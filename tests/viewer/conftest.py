"""Fixtures of the viewer tests: the viewer and a browser, on the session's service stack.

The real service (Redis, a Celery worker, the API) is the session's one stack, from the root
tests/conftest.py (``redis_url``, ``stack``), shared with tests/service: a run of both starts
it once. The viewer runs as ``roverpath viewer --port P --api URL`` in a subprocess, exactly as
a person starts it.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from stack_launcher import ServiceStack
from viewer_cdp import INSTALL_HINT, Browser, find_chromium
from viewer_helpers import HEIGHT, WIDTH, Viewer, running_viewer


@pytest.fixture(scope="module")
def viewer(stack: ServiceStack, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Viewer]:
    """The viewer on the test stack's API; its pages open empty (these tests drive a fresh
    page; tests/viewer/test_earlier_plans.py runs one that opens on the newest plan)."""
    with running_viewer(
        stack.base_url, stack.env, tmp_path_factory.mktemp("viewer"), "--no-open-newest"
    ) as v:
        yield v


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    binary = find_chromium()
    if binary is None:
        pytest.fail(f"chromium not found. {INSTALL_HINT}")
    b = Browser(binary, width=WIDTH, height=HEIGHT)
    try:
        yield b
    finally:
        b.close()
