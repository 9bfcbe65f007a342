"""Past the paper, in headless Chromium against the real stack: a plan with soil samples, the
Pareto view, an operator path drawn by clicks, the exports, and a painted soil map.

Everything is driven through the page (its inputs, buttons and clicks on the 3-D canvas), and
every number the page shows is checked against what the API answers for the same plan.
"""

from __future__ import annotations

import colorsys
import math
import re
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from PIL import Image
from roverpath_viewer import comparison as cmp
from roverpath_viewer.terrain_view import SOIL_RGB
from test_browser import DOC_FIGURES, PLAN_TIMEOUT_S, read_table, save_for_docs
from viewer_cdp import Browser
from viewer_helpers import (
    ARTIFACTS,
    HEIGHT,
    WIDTH,
    Viewer,
    _button,
    canvas_rect,
    click_button,
    dismiss_notifications,
    page_text,
    poll,
)

pytestmark = pytest.mark.slow

SAMPLES, SEED = 3, 4
assert DOC_FIGURES  # the figures of docs/viewer.md are copies of this test's screenshots


def set_input(browser: Browser, label: str, text: str) -> None:
    """Type ``text`` into the viser text or number input labelled ``label``."""
    browser.evaluate(
        f"(() => {{ let r = [...document.querySelectorAll('label')]"
        f".find(l => l.textContent.trim() === {label!r});"
        " while (r && !r.querySelector('input')) r = r.parentElement;"
        " const i = r.querySelector('input'); i.focus(); i.select(); })()"
    )
    browser.type_text(text)
    browser.evaluate("document.activeElement.blur()")
    time.sleep(0.5)  # the value reaches the server


def pick(browser: Browser, label: str, option: str) -> None:
    """Pick ``option`` in the dropdown labelled ``label``, after scrolling it into view (the
    left panel is long); only a visible option is clicked (a dropdown closed a moment ago can
    leave its options in the page while they fade)."""
    field = (
        f"document.getElementById([...document.querySelectorAll('label')]"
        f".find(l => l.textContent.trim() === {label!r}).htmlFor)"
    )
    browser.evaluate(f"{field}.scrollIntoView({{block: 'center'}})")
    time.sleep(0.5)
    rect = browser.evaluate(
        f"(() => {{ const r = {field}.getBoundingClientRect();"
        " return [r.x + r.width / 2, r.y + r.height / 2]; })()"
    )
    browser.click_at(*rect)
    at = browser.wait_for(
        f"""(() => {{
            const o = [...document.querySelectorAll('[role=option]')].find(o =>
                o.textContent.trim() === {option!r} && o.getBoundingClientRect().height > 0
                && getComputedStyle(o.closest('[role=listbox]') || o).opacity === '1');
            if (!o) return null;
            const r = o.getBoundingClientRect();
            return [r.x + r.width / 2, r.y + r.height / 2];
        }})()""",
        10,
        f"option {option} of {label}",
    )
    browser.click_at(*at)
    browser.wait_for(f"{field}.value === {option!r}", 10, f"{label} to read {option}")


def risk_table(browser: Browser) -> dict[str, dict[str, str]]:
    """The transposed table: row name → {path label → cell}."""
    rows = browser.evaluate(
        """(() => {
            const t = [...document.querySelectorAll('table')]
                .find(t => t.innerText.includes('Pareto-optimal'));
            if (!t) return null;
            const head = [...t.querySelectorAll('thead th')].map(c => c.innerText.trim());
            return Object.fromEntries([...t.querySelectorAll('tbody tr')].map(tr => {
                const cells = [...tr.querySelectorAll('td')].map(c => c.innerText.trim());
                const by = head.slice(1).map((h, i) => [h, cells[i + 1]]);
                return [cells[0], Object.fromEntries(by)];
            }));
        })()"""
    )
    return dict(rows or {})


def plot_traces(browser: Browser) -> list[list[dict[str, Any]]]:
    """The data of every plotly chart on the page (plotly keeps it on the chart's element)."""
    return list(
        browser.evaluate(
            "[...document.querySelectorAll('.js-plotly-plot')].map(p => (p.data || []).map(d => "
            "({type: d.type, name: d.name, x: d.x, y: d.y, q1: d.q1, median: d.median, q3: d.q3,"
            " text: d.text, opacity: d.marker && d.marker.opacity})))"
        )
    )


def scroll_panel_to_top(browser: Browser) -> None:
    """Scroll the comparison panel back to its top (the recommendation)."""
    browser.evaluate(
        "(() => { let e = [...document.querySelectorAll('table')].find(t => "
        "t.innerText.includes('W_L')); while (e && e.scrollHeight <= e.clientHeight + 1)"
        " e = e.parentElement; if (e) e.scrollTop = 0; })()"
    )


def _close(cell: str, value: float, decimals: int) -> bool:
    return math.isclose(float(cell), value, abs_tol=0.5 * 10**-decimals + 1e-9)


def api_get(viewer: Viewer, path: str) -> Any:
    response = httpx.get(f"{viewer.api_url}/api/v1{path}", timeout=30)
    response.raise_for_status()
    return response.json()


@pytest.fixture(scope="module")
def sampled_plan(viewer: Viewer, browser: Browser) -> dict[str, Any]:
    """The demo terrain and a plan with SAMPLES soil samples, all through the page."""
    browser.navigate(viewer.url)
    browser.wait_for(f"!!({_button('Demo terrain')})", 90, "the viser GUI")
    click_button(browser, "Demo terrain")
    browser.wait_for("document.body.innerText.includes('default demo terrain')", 60, "terrain")
    set_input(browser, "soil samples", str(SAMPLES))
    set_input(browser, "seed", str(SEED))
    click_button(browser, "Run plan")
    seen_samples = browser.wait_for(
        "(() => { const m = document.body.innerText.match(/soil samples (\\d+)\\/(\\d+)/);"
        " return m ? m[0] : null; })()",
        PLAN_TIMEOUT_S,
        "the samples' progress line",
    )
    text = browser.wait_for(
        "(() => { const m = document.body.innerText.match(/plan ([0-9a-f]{32}) (succeeded|failed"
        "|cancelled)/); return m ? m[0] : null; })()",
        PLAN_TIMEOUT_S,
        "the plan to finish in the page",
    )
    plan_id, status = text.split()[1:3]
    assert status == "succeeded", f"the plan ended {status}:\n{page_text(browser)}"
    plan = api_get(viewer, f"/plans/{plan_id}")
    assert plan["request"]["uncertainty"]["samples"] == SAMPLES
    assert plan["request"]["uncertainty"]["seed"] == SEED
    total = SAMPLES * len(plan["result"]["candidates"])
    assert seen_samples.endswith(f"/{total}"), seen_samples
    browser.wait_for(
        "document.body.innerText.includes('P(reach goal)')", 60, "the uncertainty rows"
    )
    browser.wait_for(_button("Play") + " && !" + _button("Play") + ".disabled", 120, "Play")
    time.sleep(3.0)  # software WebGL: let a few frames render
    dismiss_notifications(browser)
    return dict(plan)


def test_uncertainty_rows_and_chart_show_the_api_numbers(
    browser: Browser, sampled_plan: dict[str, Any]
) -> None:
    result = sampled_plan["result"]
    table = risk_table(browser)
    reach = table["P(reach goal)"]
    for c in result["candidates"]:
        u, label = c["uncertainty"], c["label"]
        assert u["samples"] == SAMPLES
        # "0.67 (0.21–0.94) 2/3"
        p, interval, count = reach[label].split(" ")
        lo, hi = interval.strip("()").split("–")
        assert _close(p, u["success_probability"], 2), (label, reach[label], u)
        assert _close(lo, u["success_probability_95"][0], 2), (label, reach[label], u)
        assert _close(hi, u["success_probability_95"][1], 2), (label, reach[label], u)
        assert count == f"{u['reached']}/{SAMPLES}"
        for row, key in (("energy p50 Wh", "p50"), ("energy p90 Wh", "p90")):
            if u["energy_wh"] is None:
                assert table[row][label] == "–"
            else:
                assert _close(table[row][label], u["energy_wh"][key], 3), (label, row, u)
        share, draws = table["P(least energy)"][label].split(" ")
        assert _close(share, u["p_least_energy"], 2), (label, share, u)
        assert draws == f"{u['least_energy_draws']}/{SAMPLES}"
    text = page_text(browser)
    verdict = result["uncertainty"]
    assert "Recommendation stability:" in text
    head = (
        f"Risk-aware ({SAMPLES} soil samples): path {verdict['recommended']}"
        if verdict["recommended"]
        else f"Risk-aware ({SAMPLES} soil samples): no path is reliable enough"
    )
    assert head in text
    assert verdict["recommendation"].split(";")[0] in text
    assert f"Recommended: path {cmp.recommended_label(result)}" in text  # the paper's, beside
    # the energy chart: a box per candidate that reached on some soil, p10–p90 and the median
    sampled = {
        c["label"]: c["uncertainty"]["energy_wh"]
        for c in result["candidates"]
        if c["uncertainty"]["energy_wh"]
    }
    boxes = next(
        (p for p in plot_traces(browser) if p and all(t["type"] == "box" for t in p)), None
    )
    assert boxes is not None, "no energy chart on the page"
    assert {t["name"] for t in boxes} == set(sampled)
    for t in boxes:
        e = sampled[t["name"]]
        assert t["q1"] == [e["p10"]] and t["median"] == [e["p50"]] and t["q3"] == [e["p90"]]
    left = browser.evaluate(
        "Math.min(...[...document.querySelectorAll('table, .js-plotly-plot')]"
        ".map(e => e.getBoundingClientRect().left))"
    )
    scroll_panel_to_top(browser)
    time.sleep(1.0)
    x0 = max(int(left) - 16, 0)
    shot = browser.screenshot(
        ARTIFACTS / "viewer_uncertainty.png", clip=(x0, 0, WIDTH - x0, HEIGHT)
    )
    save_for_docs(shot, "viewer_uncertainty.png")


def test_pareto_row_and_chart_show_the_front(
    browser: Browser, sampled_plan: dict[str, Any]
) -> None:
    result = sampled_plan["result"]
    pareto = result["pareto"]
    table = risk_table(browser)
    for c in result["candidates"]:
        cell = table["Pareto-optimal"][c["label"]]
        assert (cell == "yes") == c["pareto_optimal"], (c["label"], cell)
        for by in pareto["dominated_by"].get(c["label"]) or []:
            assert by in cell
    chart = next(
        (p for p in plot_traces(browser) if any(t["name"] == "Pareto front" for t in p)), None
    )
    assert chart is not None, "no Pareto chart on the page"
    front = next(t for t in chart if t["name"] == "Pareto front")
    assert sorted(front["text"]) == sorted(pareto["front"])
    for label, x, y in zip(front["text"], front["x"], front["y"], strict=True):
        assert math.isclose(x, pareto["values"][label]["energy_wh"])
        assert math.isclose(y, pareto["values"][label]["max_tilt_deg"])
    dominated = [t for t in chart if t["name"] == "dominated"]
    dominated_labels = [lb for lb, by in pareto["dominated_by"].items() if by]
    if dominated_labels:
        assert sorted(dominated[0]["text"]) == sorted(dominated_labels)
        assert dominated[0]["opacity"] < front["opacity"]
    else:
        assert not dominated
    browser.evaluate(
        "[...document.querySelectorAll('.js-plotly-plot')].find(p => (p.data || [])"
        ".some(d => d.name === 'Pareto front')).scrollIntoView()"
    )
    time.sleep(1.0)
    rect = browser.evaluate(
        "(() => { const r = [...document.querySelectorAll('.js-plotly-plot')].find(p => "
        "(p.data || []).some(d => d.name === 'Pareto front')).getBoundingClientRect();"
        " return [r.x, r.y, r.width, r.height]; })()"
    )
    x, y, w, h = (round(v) for v in rect)
    shot = browser.screenshot(ARTIFACTS / "viewer_pareto.png", clip=(x - 8, y - 8, w + 16, h + 16))
    save_for_docs(shot, "viewer_pareto.png")


def test_an_operator_path_drawn_by_clicks_is_driven_and_listed(
    viewer: Viewer, browser: Browser, sampled_plan: dict[str, Any]
) -> None:
    plan_id = sampled_plan["id"]
    click_button(browser, "Draw path")
    browser.wait_for(
        "[...document.querySelectorAll('input')].some(i => i.value === 'path waypoint')",
        10,
        "the draw-path mode",
    )
    x, y, w, h = canvas_rect(browser)
    for fx, fy in ((0.31, 0.62), (0.47, 0.62), (0.555, 0.5), (0.535, 0.41)):
        before = page_text(browser)
        browser.click_at(x + fx * w, y + fy * h)
        poll(lambda b=before: page_text(browser) != b, bool, 20, "the waypoint to appear")
    draft = browser.wait_for(
        "(() => { const m = document.body.innerText.match(/4 waypoint\\(s\\), [^\\n]*/);"
        " return m ? m[0] : null; })()",
        20,
        "four waypoints",
    )
    clicked = [(float(a), float(b)) for a, b in re.findall(r"\((-?[0-9.]+), (-?[0-9.]+)\)", draft)]
    assert len(clicked) == 4, draft
    set_input(browser, "path name", "ridge")
    click_button(browser, "Evaluate path")
    path = poll(
        lambda: api_get(viewer, f"/plans/{plan_id}/paths"),
        lambda paths: bool(paths) and paths[0]["status"] not in ("queued", "running"),
        PLAN_TIMEOUT_S,
        "the operator path to be driven",
    )[0]
    assert path["id"] == "op-1" and path["name"] == "ridge"
    # the API keeps the clicked points as given (it densifies them only for the drive)
    given = np.asarray(path["waypoints_m"])
    assert len(given) == len(clicked) and path["path_point_count"] > len(clicked)
    for point in clicked:
        assert np.hypot(*(given - point).T).min() < 0.006, (point, given[[0, -1]])
    assert np.hypot(*(given[0] - clicked[0])) < 0.006
    assert np.hypot(*(given[-1] - clicked[-1])) < 0.006
    assert path["simulation"], path
    rows = poll(
        lambda: read_table(browser),
        lambda rows: any(r["path"] == "op-1" and r["outcome"] != "queued" for r in rows),
        60,
        "op-1 in the table",
    )
    row = next(r for r in rows if r["path"] == "op-1")
    assert [r["path"].replace("★", "").strip() for r in rows][:-1] == [
        c["label"] for c in sampled_plan["result"]["candidates"]
    ]
    sim = path["simulation"]
    assert row["outcome"] == sim["status"]
    assert _close(row["length m"], path["length_m"], 2)
    for heading, key, decimals in cmp.SIM_COLUMNS:
        assert _close(row[heading], float(sim[key]), decimals), (heading, row, sim)
    # animated like the candidates, and in the charts (dashed)
    browser.wait_for(
        "document.body.innerText.includes('op-1 roll')", 30, "op-1's rover in the readout"
    )
    traces = [t["name"] for p in plot_traces(browser) for t in p]
    assert "op-1" in traces
    # driven on the plan's draws: its share of the least energy and its Pareto standing, as
    # the API's result (which merges the driven paths in) gives them
    merged = api_get(viewer, f"/plans/{plan_id}")["result"]["operator_paths"]
    op = next(p for p in merged if p["label"] == "op-1")
    risk = poll(
        lambda: risk_table(browser),
        lambda t: t.get("P(least energy)", {}).get("op-1", "–") != "–",
        60,
        "op-1's draws in the risk table",
    )
    share, draws = risk["P(least energy)"]["op-1"].split(" ")
    assert _close(share, op["uncertainty"]["p_least_energy"], 2), (risk, op)
    assert draws == f"{op['uncertainty']['least_energy_draws']}/{SAMPLES}"
    pareto_cell = risk["Pareto-optimal"]["op-1"]
    assert pareto_cell.endswith("(operator)") and not pareto_cell.startswith("–"), pareto_cell
    assert pareto_cell.startswith("yes") == op["pareto_optimal"]
    scroll_panel_to_top(browser)
    time.sleep(2.0)
    dismiss_notifications(browser)
    shot = browser.screenshot(ARTIFACTS / "viewer_operator_path.png")
    save_for_docs(shot, "viewer_operator_path.png")


def file_input_of(browser: Browser, button: str) -> str:
    """A selector of the hidden file input of the viser upload button ``button``."""
    tag = "upload-" + "".join(ch for ch in button.lower() if ch.isalnum())
    browser.evaluate(
        f"{_button(button)}.parentElement.querySelector('input[type=file]')"
        f".setAttribute('data-test', {tag!r})"
    )
    return f"input[data-test={tag}]"


def test_an_operator_path_file_uploaded_through_the_page_is_driven_and_listed(
    viewer: Viewer, browser: Browser, sampled_plan: dict[str, Any], tmp_path: Path
) -> None:
    plan_id = sampled_plan["id"]
    route = tmp_path / "route.csv"
    route.write_text("x_m,y_m\n1,1\n2.5,1.8\n4,2.4\n")
    set_input(browser, "path name", "from file")
    browser.set_files(file_input_of(browser, "Upload path file"), [route])
    paths = poll(
        lambda: api_get(viewer, f"/plans/{plan_id}/paths"),
        lambda paths: len(paths) >= 2 and paths[-1]["status"] not in ("queued", "running"),
        PLAN_TIMEOUT_S,
        "the uploaded path to be driven",
    )
    path = paths[-1]
    assert path["id"] == "op-2" and path["name"] == "from file"
    assert path["waypoints_m"][0] == [1.0, 1.0] and path["waypoints_m"][-1] == [4.0, 2.4]
    rows = poll(
        lambda: read_table(browser),
        lambda rows: any(r["path"] == "op-2" and r["outcome"] == path["status"] for r in rows),
        60,
        "op-2 in the table",
    )
    row = next(r for r in rows if r["path"] == "op-2")
    assert _close(row["length m"], path["length_m"], 2)
    for heading, key, decimals in cmp.SIM_COLUMNS:
        assert _close(row[heading], float(path["simulation"][key]), decimals), (heading, row)


def test_exports_download_the_api_files(
    viewer: Viewer, browser: Browser, sampled_plan: dict[str, Any]
) -> None:
    plan_id = sampled_plan["id"]
    # the demo terrain has no georeferencing: GeoJSON is off and the page says why
    assert browser.evaluate(f"{_button('GeoJSON of all paths')}.disabled")
    assert "this terrain is not georeferenced" in page_text(browser)
    label = cmp.recommended_label(sampled_plan["result"]) or "A"
    pick(browser, "export path", label)
    for button, api_path in (
        ("Waypoints CSV", f"/plans/{plan_id}/candidates/{label}/waypoints.csv"),
        ("Trajectory CSV", f"/plans/{plan_id}/candidates/{label}/trajectory.csv"),
    ):
        dismiss_notifications(browser)
        click_button(browser, button)
        suffix = f"-{label}-{button.split()[0].lower()}.csv"
        got = browser.wait_for(
            "(async () => { const a = [...document.querySelectorAll('a[download]')]"
            f".find(a => a.download.endsWith({suffix!r}));"
            " if (!a) return null; return await (await fetch(a.href)).text(); })()",
            60,
            f"the {button} download link",
        )
        expected = httpx.get(f"{viewer.api_url}/api/v1{api_path}", timeout=30).text
        assert got == expected, (button, got[:200], expected[:200])


def _yellow_pixels(image: np.ndarray) -> int:
    """Pixels within 8° of lete-sand's hue (44°; the lit mesh renders it at 48–52°)."""
    rgb = image.reshape(-1, 3) / 255.0
    mx, mn = rgb.max(axis=1), rgb.min(axis=1)
    keep = (mx > 0.3) & ((mx - mn) / np.maximum(mx, 1e-9) > 0.3)  # the light pales it
    hue = np.array([colorsys.rgb_to_hsv(*p)[0] * 360 for p in rgb[keep]])
    target = colorsys.rgb_to_hsv(*(c / 255 for c in SOIL_RGB["lete-sand"]))[0] * 360
    return int((np.abs(hue - target) < 8).sum()) if hue.size else 0


def _canvas(browser: Browser, name: str) -> np.ndarray:
    dismiss_notifications(browser)
    time.sleep(3.0)  # software WebGL: the new colours reach the canvas
    shot = browser.screenshot(ARTIFACTS / name)
    x, y, w, h = canvas_rect(browser)
    return np.asarray(Image.open(shot).convert("RGB"))[y : y + h, x : x + w]


def test_a_painted_soil_region_recolours_the_terrain_and_goes_into_the_next_run(
    viewer: Viewer, browser: Browser, sampled_plan: dict[str, Any]
) -> None:
    terrain_id = sampled_plan["terrain_id"]
    pick(browser, "colour by", "soil class")
    browser.wait_for(
        "document.body.innerText.includes('no soil map')", 20, "the uniform soil legend"
    )
    before = _canvas(browser, "soil_before.png")
    click_button(browser, "Paint soil region")
    browser.wait_for(
        "[...document.querySelectorAll('input')].some(i => i.value === 'soil vertex')",
        10,
        "the soil-painting mode",
    )
    x, y, w, h = canvas_rect(browser)
    for fx, fy in ((0.30, 0.68), (0.52, 0.68), (0.52, 0.47), (0.30, 0.47)):
        before_text = page_text(browser)
        browser.click_at(x + fx * w, y + fy * h)
        poll(lambda b=before_text: page_text(browser) != b, bool, 20, "the vertex to appear")
    browser.wait_for("document.body.innerText.includes('painting: 4 vertex')", 20, "4 vertices")
    pick(browser, "region soil", "lete-sand")
    click_button(browser, "Add region")
    click_button(browser, "Save soil map")
    sid = browser.wait_for(
        "(() => { const m = document.body.innerText.match(/Soil map ([0-9a-f]{8}) \\(/);"
        " return m ? m[1] : null; })()",
        60,
        "the saved soil map",
    )
    maps = api_get(viewer, f"/terrains/{terrain_id}/soil-maps")
    record = next(m for m in maps if m["id"].startswith(sid))
    assert set(record["legend"].values()) >= {"lete-sand"}
    # the page's shares are the API's
    text = page_text(browser)
    fractions: dict[str, float] = {}
    for key, share in record["soil_fractions"].items():
        name = record["legend"].get(key, key)
        fractions[name] = fractions.get(name, 0.0) + share
    for name, share in fractions.items():
        assert f"{name} {100 * share:.0f} %" in text, (name, share, text[-800:])
    browser.evaluate(
        "document.getElementById([...document.querySelectorAll('label')]"
        ".find(l => l.textContent.trim() === 'colour by').htmlFor)"
        ".scrollIntoView({block: 'center'})"
    )
    after = _canvas(browser, "viewer_soil_map.png")
    # a few path pixels (red and green blending at their edges) come near that hue anyway;
    # the painted region is about a sixth of the map: tens of thousands of pixels (about
    # 2 000 before, 44 000 after in the run that took the figure)
    yellow_before, yellow_after = _yellow_pixels(before), _yellow_pixels(after)
    assert yellow_after > yellow_before + 10_000, (yellow_before, yellow_after)
    save_for_docs(ARTIFACTS / "viewer_soil_map.png", "viewer_soil_map.png")
    # the next run names the soil map
    set_input(browser, "soil samples", "0")
    click_button(browser, "Run plan")
    plan_id = browser.wait_for(
        f"(() => {{ const m = document.body.innerText.match(/plan ([0-9a-f]{{32}})/);"
        f" return m && m[1] !== {sampled_plan['id']!r} ? m[1] : null; }})()",
        60,
        "the next plan",
    )
    plan = api_get(viewer, f"/plans/{plan_id}")
    assert plan["request"]["soil_map_id"] == record["id"]
    httpx.delete(f"{viewer.api_url}/api/v1/plans/{plan_id}", timeout=30)


def test_a_soil_class_file_uploaded_with_its_legend_becomes_the_soil_map(
    viewer: Viewer, browser: Browser, sampled_plan: dict[str, Any], tmp_path: Path
) -> None:
    terrain = api_get(viewer, f"/terrains/{sampled_plan['terrain_id']}")
    classes = np.zeros((terrain["rows"], terrain["cols"]), dtype=np.uint8)
    classes[:, : terrain["cols"] // 5] = 1  # the western fifth
    path = tmp_path / "classes.npy"
    np.save(path, classes)
    set_input(browser, "class legend", "0=lunar-regolith-simulant,1=lete-sand")
    known = {m["id"] for m in api_get(viewer, f"/terrains/{terrain['id']}/soil-maps")}
    browser.set_files(file_input_of(browser, "Upload soil classes"), [path])
    new = poll(
        lambda: [
            m
            for m in api_get(viewer, f"/terrains/{terrain['id']}/soil-maps")
            if m["id"] not in known
        ],
        bool,
        60,
        "the uploaded soil map",
    )[0]
    assert new["legend"] == {"0": "lunar-regolith-simulant", "1": "lete-sand"}
    assert new["class_counts"] == {"0": int((classes == 0).sum()), "1": int((classes == 1).sum())}
    browser.wait_for(
        f"document.body.innerText.includes('Soil map {new['id'][:8]} (lete-sand 20 %, "
        "lunar-regolith-simulant 80 %)')",
        60,
        "the page to use the uploaded map",
    )


def test_geojson_of_a_georeferenced_plan_downloads_the_api_file(
    viewer: Viewer, browser: Browser, tmp_path: Path
) -> None:
    """A plan on a GeoTIFF in UTM, made by a script and opened by id: GeoJSON is enabled and
    hands the browser the API's file."""
    from dataclasses import replace

    from rasterio.crs import CRS
    from service_helpers import SMALL_GOAL_M, SMALL_START_M, small_terrain

    from roverpath.client import RoverpathClient
    from roverpath.terrain import write_dem

    terrain = replace(
        small_terrain(), origin_m=(500_000.0, 4_000_000.0), crs_wkt=CRS.from_epsg(32633).to_wkt()
    )
    dem = tmp_path / "utm.tif"
    write_dem(terrain, dem)
    with RoverpathClient(viewer.api_url) as api:
        record = api.upload_terrain(dem)
        assert record["georeferenced"]
        plan = api.wait(
            api.submit_plan(record["id"], SMALL_START_M, SMALL_GOAL_M)["id"], timeout_s=600
        )
    assert plan["status"] == "succeeded", plan
    set_input(browser, "or plan id", plan["id"])
    click_button(browser, "Open plan")
    browser.wait_for(
        f"document.body.innerText.includes('plan {plan['id']} succeeded')", 60, "the plan"
    )
    browser.wait_for(f"!{_button('GeoJSON of all paths')}.disabled", 60, "GeoJSON enabled")
    assert "in the DEM's map coordinates and CRS" in page_text(browser)
    dismiss_notifications(browser)
    click_button(browser, "GeoJSON of all paths")
    got = browser.wait_for(
        "(async () => { const a = [...document.querySelectorAll('a[download]')]"
        ".find(a => a.download.endsWith('-paths.geojson'));"
        " if (!a) return null; return await (await fetch(a.href)).text(); })()",
        60,
        "the GeoJSON download link",
    )
    expected = httpx.get(f"{viewer.api_url}/api/v1/plans/{plan['id']}/paths.geojson", timeout=30)
    assert got == expected.text
    assert '"crs"' in got
