"""Request ids, log lines and /metrics through the real API and worker."""

from __future__ import annotations

import io
import json
import logging
import re
import time
from typing import Any

import httpx
import psutil
import pytest
from prometheus_client.parser import text_string_to_metric_families
from service_helpers import SMALL_GOAL_M, SMALL_START_M, dem_file, small_terrain, wait_for_plan
from stack_launcher import start_api, wait_until_healthy

from roverpath.devstack import free_port, stop_process
from roverpath.observability.context import accepted_request_id, job_context
from roverpath.observability.logs import configure_logging

HEX_ID = re.compile(r"[0-9a-f]{32}")


def _metrics(http: httpx.Client) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    r = http.get("/metrics")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain")
    return {
        (s.name, tuple(sorted(s.labels.items()))): s.value
        for family in text_string_to_metric_families(r.text)
        for s in family.samples
    }


def test_a_plausible_request_id_comes_back_and_a_forged_one_is_replaced(
    http: httpx.Client,
) -> None:
    r = http.get("/api/v1/plans/pl-nothere", headers={"X-Request-ID": "ops-tool:42"})
    assert r.status_code == 404
    assert r.headers["X-Request-ID"] == "ops-tool:42"
    assert r.json()["request_id"] == "ops-tool:42"  # inside the problem document too
    for forged in ("a b", "x" * 129, "<script>", "line\u00e9"):
        r = http.get("/healthz", headers={"X-Request-ID": forged.encode("utf-8")})
        assert HEX_ID.fullmatch(r.headers["X-Request-ID"]), forged
    generated = {http.get("/healthz").headers["X-Request-ID"] for _ in range(3)}
    assert len(generated) == 3 and all(HEX_ID.fullmatch(g) for g in generated)


def test_refusals_of_the_outer_layers_carry_the_request_id(http: httpx.Client) -> None:
    # 413 from the body-size limit, before any route runs
    r = http.post(
        "/api/v1/plans",
        content=b"{" + b" " * (2 * 2**20) + b"}",
        headers={"Content-Type": "application/json", "X-Request-ID": "big-body"},
    )
    assert r.status_code == 413
    assert r.headers["X-Request-ID"] == "big-body" and r.json()["request_id"] == "big-body"
    # 422 of validation
    r = http.post("/api/v1/plans", json={"terrain_id": 3}, headers={"X-Request-ID": "bad-body"})
    assert r.status_code == 422 and r.json()["request_id"] == "bad-body"


def test_a_plan_keeps_its_request_id_and_its_jobs_log_it(
    stack: Any, http: httpx.Client, tmp_path: Any
) -> None:
    name, content, _ = dem_file("npy", small_terrain(), tmp_path)
    r = http.post(
        "/api/v1/terrains",
        files={"file": (name, content)},
        data={"resolution_m": str(small_terrain().resolution_m)},
    )
    assert r.status_code == 201, r.text
    body = {
        "terrain_id": r.json()["id"],
        "start_m": list(SMALL_START_M),
        "goal_m": list(SMALL_GOAL_M),
        "planner": {"max_candidates": 1},
    }
    request_id = f"submit-{time.time_ns()}"
    r = http.post("/api/v1/plans", json=body, headers={"X-Request-ID": request_id})
    assert r.status_code == 202, r.text
    plan_id = r.json()["id"]
    assert r.json()["request_id"] == request_id
    done = wait_for_plan(http, plan_id, timeout_s=240)
    assert done["status"] == "succeeded" and done["request_id"] == request_id

    # every job of the plan logged under its plan id and the request id that made it
    log_text = (stack.logs / "worker.log").read_text(errors="replace")
    ours = [line for line in log_text.splitlines() if f"plan={plan_id}" in line]
    assert any("planning job ended" in line for line in ours), log_text[-3000:]
    assert any("simulation job ended" in line for line in ours)
    assert any("evaluation job ended" in line for line in ours)
    assert all(f"req={request_id}" in line for line in ours if "job " in line)

    figures = _metrics(http)
    route = (("method", "POST"), ("route", "/api/v1/plans"), ("status", "202"))
    assert figures[("roverpath_http_requests_total", route)] >= 1
    assert figures[("roverpath_plans_total", (("status", "submitted"),))] >= 1
    assert figures[("roverpath_plans_total", (("status", "succeeded"),))] >= 1
    for stage in ("planning", "simulation", "evaluation"):
        count = figures[("roverpath_stage_duration_seconds_count", (("stage", stage),))]
        inf = figures[
            ("roverpath_stage_duration_seconds_bucket", (("le", "+Inf"), ("stage", stage)))
        ]
        assert count >= 1 and inf == count
    assert figures[("roverpath_workers_live", ())] >= 1
    assert figures[("roverpath_store_up", ())] == 1
    assert ("roverpath_queue_messages", ()) in figures


def test_request_series_use_route_templates_not_ids(http: httpx.Client) -> None:
    for n in range(3):
        http.get(f"/api/v1/plans/pl-missing{n}")
    http.get("/no/such/route")
    figures = _metrics(http)
    routes = {dict(labels).get("route") for name, labels in figures if "http_requests" in name}
    assert "/api/v1/plans/{plan_id}" in routes and "unmatched" in routes
    assert not [r for r in routes if r and "pl-missing" in r]


def test_the_processes_of_one_port_sum_their_request_series(
    stack: Any, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """``roverpath serve --workers 2``: a scrape reaches either process, and each answers the
    requests of both (prometheus_client's multiprocess mode, set up by ``roverpath serve``)."""
    port = free_port()
    log = tmp_path_factory.mktemp("two-api") / "api.log"
    process = start_api(stack.env, log, port, processes=2)
    url = f"http://127.0.0.1:{port}"
    try:
        wait_until_healthy(url, process, log)
        deadline = time.monotonic() + 30
        while len(psutil.Process(process.pid).children()) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        series = (
            "roverpath_http_requests_total",
            (("method", "GET"), ("route", "/api/v1/plans/{plan_id}"), ("status", "404")),
        )
        for n in range(40):  # a connection each: the kernel spreads them over the processes
            with httpx.Client(base_url=url) as client:
                assert client.get(f"/api/v1/plans/{n:032x}").status_code == 404
        counts = []
        for _ in range(10):
            with httpx.Client(base_url=url) as client:
                counts.append(_metrics(client).get(series))
        assert counts == [40.0] * 10
    finally:
        stop_process(process, wait_s=20)


def test_json_log_lines_carry_the_ids(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROVERPATH_LOG_FORMAT", "json")
    stream = io.StringIO()
    handler = configure_logging("worker", stream=stream)
    try:
        with job_context("pl-1", "req-1"):
            logging.getLogger("roverpath.test").warning("inside %s", "a job")
        logging.getLogger("roverpath.test").warning("outside")
    finally:
        logging.getLogger().removeHandler(handler)
    inside, outside = (json.loads(line) for line in stream.getvalue().splitlines())
    assert inside["message"] == "inside a job" and inside["component"] == "worker"
    assert (inside["plan_id"], inside["request_id"]) == ("pl-1", "req-1")
    assert (outside["plan_id"], outside["request_id"]) == (None, None)
    monkeypatch.setenv("ROVERPATH_LOG_FORMAT", "yaml")
    with pytest.raises(ValueError, match="text or json"):
        configure_logging("api", stream=io.StringIO())


def test_accepted_request_ids() -> None:
    assert accepted_request_id("a-b_c.d:e@f") == "a-b_c.d:e@f"
    assert HEX_ID.fullmatch(accepted_request_id(None))
    assert HEX_ID.fullmatch(accepted_request_id("x\r\ninjected: 1"))


def test_plan_reads_are_conditional_and_can_leave_the_result_out(
    http: httpx.Client, tmp_path: Any
) -> None:
    name, content, _ = dem_file("npy", small_terrain(), tmp_path)
    r = http.post(
        "/api/v1/terrains",
        files={"file": (name, content)},
        data={"resolution_m": str(small_terrain().resolution_m)},
    )
    body = {
        "terrain_id": r.json()["id"],
        "start_m": list(SMALL_START_M),
        "goal_m": list(SMALL_GOAL_M),
        "planner": {"max_candidates": 1},
    }
    plan_id = http.post("/api/v1/plans", json=body).json()["id"]
    done = wait_for_plan(http, plan_id, timeout_s=240)
    full = http.get(f"/api/v1/plans/{plan_id}")
    etag = full.headers["ETag"]
    assert etag == f'"{plan_id}.{done["version"]}"' and full.json()["result"] is not None
    again = http.get(f"/api/v1/plans/{plan_id}", headers={"If-None-Match": etag})
    assert again.status_code == 304 and again.content == b"" and again.headers["ETag"] == etag
    weak = http.get(f"/api/v1/plans/{plan_id}", headers={"If-None-Match": f'"x", W/{etag}'})
    assert weak.status_code == 304
    stale = http.get(f"/api/v1/plans/{plan_id}", headers={"If-None-Match": f'"{plan_id}.1"'})
    assert stale.status_code == 200 and stale.json() == full.json()
    # the summary read: the same plan without its result, under its own tag
    summary = http.get(f"/api/v1/plans/{plan_id}", params={"result": "false"})
    assert summary.json()["result"] is None and summary.headers["ETag"] != etag
    assert {k: v for k, v in summary.json().items() if k != "result"} == {
        k: v for k, v in full.json().items() if k != "result"
    }
