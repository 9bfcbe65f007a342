"""Shared bits of the viewer tests (a module of its own: conftests are not importable)."""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import httpx
import pytest
from stack_launcher import start_api, wait_until_healthy
from viewer_cdp import Browser

from roverpath.devstack import free_port, stop_process

T = TypeVar("T")

ARTIFACTS = Path(__file__).resolve().parents[1] / "artifacts" / "viewer"
WIDTH, HEIGHT = 1800, 1200  # the browser window, CSS pixels


@dataclass
class Viewer:
    """A running ``roverpath viewer``: its URL, the API it talks to, its log."""

    url: str
    api_url: str
    log: Path


def _button(text: str) -> str:
    return f"[...document.querySelectorAll('button')].find(b => b.textContent.trim() === {text!r})"


def click_button(browser: Browser, text: str) -> None:
    browser.wait_for(f"!!({_button(text)}) && !{_button(text)}.disabled", 60, f"button {text}")
    browser.evaluate(f"{_button(text)}.click()")


def dismiss_notifications(browser: Browser) -> None:
    browser.evaluate(
        "document.querySelectorAll('.mantine-Notification-closeButton').forEach(b => b.click())"
    )


def page_text(browser: Browser) -> str:
    return str(browser.evaluate("document.body.innerText"))


def notifications(browser: Browser) -> str:
    """The text of the notifications on screen."""
    return str(
        browser.evaluate(
            "[...document.querySelectorAll('.mantine-Notification-root')]"
            ".map(n => n.innerText).join('\\n')"
        )
    )


def choose(browser: Browser, label: str, option: str) -> None:
    """Pick ``option`` in the viser dropdown labelled ``label`` (a Mantine Select), scrolled
    into view first (the left panel is longer than the window)."""
    browser.evaluate(
        f"""(() => {{
            const l = [...document.querySelectorAll('label')]
                .find(l => l.textContent.trim() === {label!r});
            document.getElementById(l.htmlFor).scrollIntoView({{block: 'center'}});
        }})()"""
    )
    time.sleep(0.3)  # the scroll settles
    rect = browser.evaluate(
        f"""(() => {{
            const l = [...document.querySelectorAll('label')]
                .find(l => l.textContent.trim() === {label!r});
            const r = document.getElementById(l.htmlFor).getBoundingClientRect();
            return [r.x + r.width / 2, r.y + r.height / 2];
        }})()"""
    )
    browser.click_at(*rect)
    at = browser.wait_for(
        f"""(() => {{
            const o = [...document.querySelectorAll('[role=option]')]
                .find(o => o.textContent.trim() === {option!r});
            if (!o) return null;
            const r = o.getBoundingClientRect();
            return [r.x + r.width / 2, r.y + r.height / 2];
        }})()""",
        10,
        f"option {option} of {label}",
    )
    browser.click_at(*at)
    browser.wait_for(
        f"[...document.querySelectorAll('label')].find(l => l.textContent.trim() === {label!r})"
        f" && document.getElementById([...document.querySelectorAll('label')]"
        f".find(l => l.textContent.trim() === {label!r}).htmlFor).value === {option!r}",
        10,
        f"{label} to read {option}",
    )


def vector_value(browser: Browser, label: str) -> tuple[float, float]:
    """The two numbers of the viser vector input labelled ``label``."""
    values = browser.evaluate(
        f"""(() => {{
            const l = [...document.querySelectorAll('label')]
                .find(l => l.textContent.trim() === {label!r});
            let row = l;
            while (row && row.querySelectorAll('input').length < 2) row = row.parentElement;
            return [...row.querySelectorAll('input')].slice(0, 2).map(i => Number(i.value));
        }})()"""
    )
    return float(values[0]), float(values[1])


def canvas_rect(browser: Browser) -> tuple[int, int, int, int]:
    """(x, y, width, height) of the largest canvas: the 3-D scene."""
    rect = browser.evaluate(
        """(() => {
            const cs = [...document.querySelectorAll('canvas')].map(c => c.getBoundingClientRect());
            cs.sort((a, b) => b.width * b.height - a.width * a.height);
            const r = cs[0];
            return r ? [r.x, r.y, r.width, r.height] : null;
        })()"""
    )
    assert rect, "the page has no canvas: the 3-D scene did not start"
    x, y, w, h = (round(v) for v in rect)
    return x, y, w, h


@contextlib.contextmanager
def running_viewer(
    api_url: str, env: dict[str, str], log_dir: Path, *extra: str
) -> Iterator[Viewer]:
    """``roverpath viewer --port P --api URL [extra]`` in a subprocess, until the block ends."""
    port = free_port()
    log_path = log_dir / "viewer.log"
    log = log_path.open("wb")
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "roverpath.cli",
            "viewer",
            "--port",
            str(port),
            "--api",
            api_url,
            *list(extra),
        ],
        env={**os.environ, **env},
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            if process.poll() is not None:
                pytest.fail(f"the viewer exited with {process.returncode}:\n{log_path.read_text()}")
            try:
                if httpx.get(url, timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"the viewer did not answer in 60 s:\n{log_path.read_text()}")
            time.sleep(0.2)
        yield Viewer(url=url, api_url=api_url, log=log_path)
    finally:
        stop_process(process, wait_s=10)


@dataclass
class Api:
    """A running API process of its own (``roverpath serve``)."""

    url: str
    log: Path  # the API's log at level info: one access line per request (api/observe.py)

    def requests(self, method: str, path: str) -> list[str]:
        """The access-log lines of ``method path`` (without its query) so far."""
        line_of = re.compile(
            rf"roverpath\.api\.access (?:\[[^\]]*\] )?"
            rf"{re.escape(method)} {re.escape(path)} \d{{3}} "
        )
        return [line for line in self.log.read_text().splitlines() if line_of.search(line)]


@contextlib.contextmanager
def running_api(env: dict[str, str], log_dir: Path) -> Iterator[Api]:
    """A second API on the test stack's Redis with ``env`` (e.g. another upload limit)."""
    port = free_port()
    log_path = log_dir / "api.log"
    process = start_api(
        {**os.environ, **env, "PYTHONUNBUFFERED": "1"}, log_path, port, log_level="info"
    )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_until_healthy(url, process, log_path)
        yield Api(url=url, log=log_path)
    finally:
        stop_process(process, wait_s=10)


def poll(read: Callable[[], T], done: Callable[[T], bool], timeout_s: float, what: str) -> T:
    """Call ``read`` until ``done`` holds for its value; that value."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = read()
        if done(value):
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"waited {timeout_s:g} s for {what} (last: {value!r})")
        time.sleep(0.25)
