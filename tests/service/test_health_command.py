"""``roverpath health api|worker|viewer`` (the containers' health checks) against the running
service, and the message of a command whose optional extra is not installed."""

from __future__ import annotations

import socket
from collections.abc import Iterator
from typing import Any
from urllib.parse import urlsplit

import pytest

from roverpath.cli import extra_for_module, main
from roverpath.settings import get_settings


@pytest.fixture()
def stack_settings(stack: Any, monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    monkeypatch.setenv("REDIS_URL", stack.redis_url)
    monkeypatch.setenv("ROVERPATH_KEY_PREFIX", stack.key_prefix)
    get_settings.cache_clear()
    yield
    get_settings.cache_clear()


def test_api_health_is_its_healthz(stack: Any, capsys: pytest.CaptureFixture[str]) -> None:
    port = str(urlsplit(stack.base_url).port)
    assert main(["health", "api", "--port", port]) == 0
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        closed = str(s.getsockname()[1])
    assert main(["health", "viewer", "--port", closed, "--timeout-s", "1"]) == 1
    assert "does not answer" in capsys.readouterr().err


def test_worker_health_is_its_heartbeat(
    stack: Any,
    stack_settings: None,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    host = stack.worker_name.split("@", 1)[1]  # the stack's worker beats as test-…@localhost
    monkeypatch.setattr(socket, "gethostname", lambda: host)
    assert main(["health", "worker"]) == 0
    monkeypatch.setattr(socket, "gethostname", lambda: "a-host-without-workers")
    assert main(["health", "worker"]) == 1
    assert "no worker on a-host-without-workers" in capsys.readouterr().err


def test_a_missing_extra_is_named() -> None:
    assert extra_for_module("uvicorn.main") == "server"
    assert extra_for_module("celery") == "server"
    assert extra_for_module("viser") == "viewer"
    assert extra_for_module("numpy") is None
