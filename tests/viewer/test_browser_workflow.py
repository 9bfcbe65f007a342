"""The rest of the workflow in headless Chromium: picking the start and goal on the terrain,
switching the colour layer, uploading a DEM, and what the page does when a file is over the
limit or the API cannot be reached (a notification, and a page that still answers)."""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from roverpath_viewer.uploads import human_bytes
from viewer_cdp import Browser
from viewer_helpers import (
    _button,
    canvas_rect,
    choose,
    click_button,
    notifications,
    page_text,
    poll,
    running_api,
    running_viewer,
    vector_value,
)

from roverpath.devstack import free_port

pytestmark = pytest.mark.slow

UPLOAD_INPUT = "input[type=file]"


# every notification text the page shows from now on (a DOM observer: none is missed)
SEEN_NOTIFICATIONS = """(() => {
    window.seenNotifications = [];
    const look = () => document.querySelectorAll('.mantine-Notification-root').forEach(n => {
        const seen = window.seenNotifications;
        if (!seen.includes(n.innerText)) seen.push(n.innerText);
    });
    new MutationObserver(look).observe(document.body,
        {subtree: true, childList: true, characterData: true});
})()"""


def open_page(browser: Browser, url: str) -> None:
    browser.navigate(url)
    browser.wait_for(f"!!({_button('Demo terrain')})", 90, "the viser GUI")


def asc_file(path: Path, rows: int, cols: int, cell_m: float) -> Path:
    """An ESRI ASCII grid of a gentle bowl."""
    r, c = np.mgrid[0:rows, 0:cols]
    z = 0.002 * ((r - rows / 2) ** 2 + (c - cols / 2) ** 2)
    header = f"ncols {cols}\nnrows {rows}\nxllcenter 0\nyllcenter 0\ncellsize {cell_m}\n"
    path.write_text(header + "\n".join(" ".join(f"{v:.4f}" for v in row) for row in z) + "\n")
    return path


@pytest.fixture(scope="module")
def demo_page(viewer, browser: Browser) -> Iterator[Browser]:  # type: ignore[no-untyped-def]
    open_page(browser, viewer.url)
    click_button(browser, "Demo terrain")
    browser.wait_for("document.body.innerText.includes('default demo terrain')", 60, "terrain")
    yield browser


def test_clicks_on_the_terrain_set_the_start_then_the_goal(demo_page: Browser) -> None:
    b = demo_page
    start0, goal0 = vector_value(b, "start x, y m"), vector_value(b, "goal x, y m")
    choose(b, "click sets", "start")
    x, y, w, h = canvas_rect(b)
    b.click_at(x + 0.5 * w, y + 0.55 * h)  # the camera looks at the middle of the map
    start = poll(lambda: vector_value(b, "start x, y m"), lambda v: v != start0, 20, "start")
    assert 0.0 <= start[0] <= 7.84 and 0.0 <= start[1] <= 7.84, start
    # picking goes on with the goal
    b.wait_for(
        "[...document.querySelectorAll('input')].some(i => i.value === 'goal')", 10, "goal mode"
    )
    b.click_at(x + 0.6 * w, y + 0.4 * h)
    b.wait_for(
        "[...document.querySelectorAll('input')].some(i => i.value === 'off')", 10, "mode off"
    )
    goal = poll(lambda: vector_value(b, "goal x, y m"), lambda v: v != goal0, 20, "goal")
    assert 0.0 <= goal[0] <= 7.84 and 0.0 <= goal[1] <= 7.84, goal
    assert goal[1] > start[1], "the second click was further up the screen: further north"


def test_each_tab_has_its_own_state(demo_page: Browser, viewer) -> None:  # type: ignore[no-untyped-def]
    tab = demo_page.open_tab()
    try:
        open_page(tab, viewer.url)
        assert "No terrain yet" in page_text(tab)  # the demo terrain of the first tab is not here
        click_button(tab, "Demo terrain")
        tab.wait_for("document.body.innerText.includes('default demo terrain')", 60, "terrain")
        choose(tab, "colour by", "slope")
        tab.wait_for("document.body.innerText.includes('slope 0°')", 20, "the slope legend")
    finally:
        tab.close()
        demo_page.send("Page.bringToFront")  # a background tab gets no animation frames
    assert "slope 0°" not in page_text(demo_page)  # the first tab still shows elevation
    assert "elevation -" in page_text(demo_page)


def test_colour_by_slope_recolours_the_terrain(demo_page: Browser) -> None:
    choose(demo_page, "colour by", "slope")
    demo_page.wait_for("document.body.innerText.includes('slope 0°')", 20, "the slope legend")
    choose(demo_page, "colour by", "roughness")
    demo_page.wait_for("document.body.innerText.includes('roughness (3×3')", 20, "roughness")
    choose(demo_page, "colour by", "elevation")


def test_a_dem_uploaded_through_the_page_is_shown(demo_page: Browser, tmp_path: Path) -> None:
    dem = asc_file(tmp_path / "bowl.asc", rows=30, cols=40, cell_m=0.2)
    demo_page.set_files(UPLOAD_INPUT, [dem])
    demo_page.wait_for(
        "document.body.innerText.includes('30×40 cells of 0.2 m')", 60, "the uploaded terrain"
    )


def test_a_plan_made_elsewhere_opens_by_its_id(demo_page: Browser, viewer) -> None:  # type: ignore[no-untyped-def]
    """A mission-operations script plans through the API; the engineer opens it in the page."""
    from roverpath.client import RoverpathClient

    with RoverpathClient(viewer.api_url) as api:
        terrain = api.fractal_terrain(size_m=6.4, nodes=40, hurst=0.8, sigma_m=0.12, seed=7)
        plan = api.submit_plan(terrain["id"], (1.0, 1.0), (5.0, 5.0))
        done = api.wait(plan["id"], timeout_s=600)
    assert done["status"] == "succeeded"
    labels = [c["label"] for c in done["result"]["candidates"]]
    demo_page.wait_for(
        "[...document.querySelectorAll('label')].some(l => l.textContent.trim() === 'or plan id')",
        10,
        "the earlier-plans folder",
    )
    demo_page.evaluate(
        "(() => { let r = [...document.querySelectorAll('label')]"
        ".find(l => l.textContent.trim() === 'or plan id');"
        " while (r && !r.querySelector('input')) r = r.parentElement;"
        " const i = r.querySelector('input'); i.focus(); i.select(); })()"
    )
    demo_page.type_text(plan["id"])
    time.sleep(0.5)  # the text reaches the server
    click_button(demo_page, "Open plan")
    demo_page.wait_for(
        f"document.body.innerText.includes('plan {plan['id']} succeeded')", 60, "the plan"
    )
    demo_page.wait_for(
        f"(() => {{ const t = [...document.querySelectorAll('table')].find(t => "
        f"t.innerText.includes('W_L')); return t && t.querySelectorAll('tbody tr').length === "
        f"{len(labels)}; }})()",
        60,
        "its table",
    )
    assert "40×40 cells of 0.16 m" in page_text(demo_page)  # its own terrain came with it


def test_a_file_over_the_limit_is_refused_before_it_reaches_the_api(
    stack,  # type: ignore[no-untyped-def]
    browser: Browser,
    tmp_path_factory: pytest.TempPathFactory,
    tmp_path: Path,
) -> None:
    """An API that takes DEMs up to 16 KiB: the page reads that limit from the API, refuses a
    25 KiB file when the browser announces it (its parts are dropped, never buffered), keeps
    its state and its upload button, and the next, smaller file is the first the API sees."""
    limit = 16 * 1024
    big = asc_file(tmp_path / "big.asc", rows=60, cols=60, cell_m=0.2)
    small = asc_file(tmp_path / "bowl.asc", rows=30, cols=40, cell_m=0.2)
    size = big.stat().st_size
    assert size > limit > small.stat().st_size + 2048  # room for the multipart envelope
    log_dir = tmp_path_factory.mktemp("small-limit-api")
    with (
        running_api({**stack.env, "ROVERPATH_MAX_UPLOAD_BYTES": str(limit)}, log_dir) as api,
        running_viewer(api.url, stack.env, log_dir, "--no-open-newest") as v,
    ):
        open_page(browser, v.url)
        browser.wait_for(
            'document.body.innerText.includes("Files up to 16 KiB (the API\'s limit).")',
            30,
            "the limit read from the API",
        )
        assert api.requests("GET", "/api/v1/limits")
        browser.evaluate(SEEN_NOTIFICATIONS)
        browser.set_files(UPLOAD_INPUT, [big])
        told = browser.wait_for(
            "(() => { const t = [...document.querySelectorAll('.mantine-Notification-root')]"
            ".map(n => n.innerText).join('\\n'); return t.includes('Upload refused') ? t : null;"
            " })()",
            30,
            "the refusal notification",
        )
        assert (
            f"big.asc is {human_bytes(size)}; the limit is 16 KiB (the API's limit). "
            "Nothing was sent to the API" in told
        ), told
        # viser's own "Uploading big.asc" progress is gone and the upload button is back
        browser.wait_for(
            "![...document.querySelectorAll('.mantine-Notification-root')]"
            ".some(n => n.innerText.includes('Uploading big.asc'))"
            f" && !{_button('Upload DEM')}.disabled",
            30,
            "viser's upload notification to go and the button to come back",
        )
        seen = browser.evaluate("window.seenNotifications")
        about_big = [text for text in seen if "big.asc" in text]
        assert any("Uploading big.asc" in text for text in about_big), seen  # viser showed it
        assert not any("uploaded successfully" in text for text in about_big), about_big
        assert "No terrain yet" in page_text(browser)
        assert api.requests("POST", "/api/v1/terrains") == []
        # the page still uploads, and that file is the first upload the API gets
        browser.set_files(UPLOAD_INPUT, [small])
        browser.wait_for(
            "document.body.innerText.includes('30×40 cells of 0.2 m')", 60, "the smaller DEM"
        )
        posts = api.requests("POST", "/api/v1/terrains")
        assert len(posts) == 1 and " 201 " in posts[0], posts


def test_an_unreachable_api_gives_a_notification_and_the_page_still_answers(
    browser: Browser, tmp_path_factory: pytest.TempPathFactory
) -> None:
    dead_api = f"http://127.0.0.1:{free_port()}"  # nothing listens there
    with running_viewer(dead_api, {}, tmp_path_factory.mktemp("lonely-viewer")) as v:
        open_page(browser, v.url)
        click_button(browser, "Demo terrain")
        # wait for this action's own failure: the tab's listing of earlier plans, on open,
        # fails against the dead API too and says "cannot reach the API" first
        browser.wait_for(
            "document.body.innerText.includes('Failed: making the demo terrain')",
            60,
            "the failure",
        )
        assert "cannot reach the API" in notifications(browser)
        click_button(browser, "Run plan")  # the page still answers
        browser.wait_for("document.body.innerText.includes('No terrain')", 20, "its answer")


def test_a_slow_api_shows_waiting_then_a_timeout_and_never_freezes_the_page(
    browser: Browser, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """An API that accepts connections and never answers (overloaded, hung)."""
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(16)
    held: list[socket.socket] = []
    stop = threading.Event()

    def accept() -> None:
        listener.settimeout(0.2)
        while not stop.is_set():
            with contextlib.suppress(OSError):
                held.append(listener.accept()[0])

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    hung_api = f"http://127.0.0.1:{listener.getsockname()[1]}"
    try:
        log_dir = tmp_path_factory.mktemp("patient-viewer")
        with running_viewer(hung_api, {}, log_dir, "--api-timeout-s", "6") as v:
            open_page(browser, v.url)
            click_button(browser, "Demo terrain")
            browser.wait_for(
                "document.body.innerText.includes('Waiting for the API')", 20, "the waiting note"
            )
            click_button(browser, "Run plan")  # the page answers while the call hangs
            browser.wait_for("document.body.innerText.includes('No terrain')", 20, "its answer")
            browser.wait_for(
                "document.body.innerText.includes('Failed: making the demo terrain')",
                30,
                "the timeout",
            )
            assert "did not answer in time" in notifications(browser)
    finally:
        stop.set()
        thread.join(timeout=5)
        for conn in held:
            conn.close()
        listener.close()
