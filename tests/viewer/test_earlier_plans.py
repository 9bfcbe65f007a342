"""Earlier plans: the page lists the plans the API holds (GET /api/v1/plans) and opens one."""

from __future__ import annotations

import time

import pytest
from viewer_cdp import Browser
from viewer_helpers import _button, choose, click_button, running_viewer

pytestmark = pytest.mark.slow


def test_a_plan_made_elsewhere_is_listed_after_refresh_and_opens(viewer, browser: Browser) -> None:  # type: ignore[no-untyped-def]
    from roverpath.client import RoverpathClient

    with RoverpathClient(viewer.api_url) as api:
        terrain = api.fractal_terrain(size_m=6.4, nodes=40, hurst=0.8, sigma_m=0.12, seed=7)
        plan = api.submit_plan(terrain["id"], (1.0, 1.0), (5.0, 5.0))
        done = api.wait(plan["id"], timeout_s=600)
        listed = api.list_plans()
    assert done["status"] == "succeeded"
    assert plan["id"] in [p["id"] for p in listed]
    browser.navigate(viewer.url)  # a fresh page: its list comes from the API alone
    browser.wait_for(f"!!({_button('Refresh list')})", 90, "the viser GUI")
    click_button(browser, "Refresh list")
    created = time.strftime("%H:%M:%S", time.localtime(done["created_at"]))
    option = f"{plan['id'][:8]} · {created} · succeeded"
    choose(browser, "plan", option)
    click_button(browser, "Open plan")
    browser.wait_for(
        f"document.body.innerText.includes('plan {plan['id']} succeeded')", 60, "the plan"
    )
    assert "40×40 cells of 0.16 m" in browser.evaluate("document.body.innerText")


@pytest.fixture(scope="module")
def opening_viewer(stack, tmp_path_factory):  # type: ignore[no-untyped-def]
    """A viewer as `roverpath viewer` runs by default: a new page opens on the newest plan."""
    with running_viewer(stack.base_url, stack.env, tmp_path_factory.mktemp("opening")) as v:
        yield v


def test_a_fresh_page_opens_the_newest_plan(opening_viewer, browser: Browser) -> None:  # type: ignore[no-untyped-def]
    from roverpath.client import RoverpathClient

    viewer = opening_viewer
    with RoverpathClient(viewer.api_url) as api:
        terrain = api.fractal_terrain(size_m=6.4, nodes=40, hurst=0.8, sigma_m=0.12, seed=8)
        plan = api.submit_plan(terrain["id"], (1.0, 1.0), (5.0, 5.0))
        assert api.wait(plan["id"], timeout_s=600)["status"] == "succeeded"
        newest = api.list_plans(limit=1)[0]["id"]
    assert newest == plan["id"]
    browser.navigate(viewer.url)  # no click: the page shows it with its terrain and candidates
    browser.wait_for(
        f"document.body.innerText.includes('plan {newest} succeeded')", 90, "the newest plan"
    )
    assert "40×40 cells of 0.16 m" in browser.evaluate("document.body.innerText")


def test_a_plan_link_opens_that_plan_not_the_newest(opening_viewer, browser: Browser) -> None:  # type: ignore[no-untyped-def]
    from roverpath.client import RoverpathClient

    viewer = opening_viewer
    with RoverpathClient(viewer.api_url) as api:
        terrain = api.fractal_terrain(size_m=8.0, nodes=50, hurst=0.8, sigma_m=0.12, seed=9)
        linked = api.submit_plan(terrain["id"], (1.0, 1.0), (6.0, 6.0))
        assert api.wait(linked["id"], timeout_s=600)["status"] == "succeeded"
        other = api.fractal_terrain(size_m=6.4, nodes=40, hurst=0.8, sigma_m=0.12, seed=10)
        newer = api.submit_plan(other["id"], (1.0, 1.0), (5.0, 5.0))
        assert api.wait(newer["id"], timeout_s=600)["status"] == "succeeded"
    page = f"{viewer.url}/plan/{linked['id']}"
    for link in (f"{viewer.url}/?plan={linked['id']}", page):  # the first redirects to the page
        browser.navigate(link, lands_on=page)
        browser.wait_for(
            f"document.body.innerText.includes('plan {linked['id']} succeeded')", 90, "the plan"
        )
        text = browser.evaluate("document.body.innerText")
        assert "50×50 cells of 0.16 m" in text and newer["id"] not in text.split("plan ")[1]
        # the page offers the link to what it shows
        href = browser.evaluate(
            "Array.from(document.querySelectorAll('a')).map(a => a.getAttribute('href'))"
            ".find(h => h && h.includes('/plan/'))"
        )
        assert href == f"/plan/{linked['id']}"


def test_a_link_to_an_unknown_plan_says_so(opening_viewer, browser: Browser) -> None:  # type: ignore[no-untyped-def]
    browser.navigate(f"{opening_viewer.url}/plan/{'0' * 32}")
    browser.wait_for(
        "document.body.innerText.includes('there is no plan')", 90, "the refusal of the link"
    )
