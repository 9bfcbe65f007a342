"""The status read's own route (api/status_route.py) against the FastAPI route it stands in
front of: for every request it takes, the same status, headers and body as the FastAPI route
gives with the fast route taken out of the same app; what it does not take still reaches the
FastAPI route; request ids, metrics and the rate limit are kept."""

from __future__ import annotations

import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import httpx
import pytest
from service_helpers import scratch_prefix

from roverpath.api.app import create_app
from roverpath.api.status_route import PlanStatusRoute
from roverpath.services.access import owner_of_key
from roverpath.settings import Settings

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

KEY = "k3y-for-the-status-route-0123456789"
OTHER = "another-k3y-for-the-status-route-xy"
READS = 9
#: the headers that must agree (the request id differs by design, the date is not sent)
COMPARED = (
    "etag",
    "cache-control",
    "content-type",
    "content-length",
    "www-authenticate",
    "retry-after",
    "ratelimit-limit",
    "ratelimit-remaining",
    "ratelimit-reset",
    "ratelimit-policy",
    "x-content-type-options",
    "referrer-policy",
    "content-security-policy",
)
RESULT = {
    "terrain": {"rows": 50, "cols": 50},
    "candidates": [
        {"label": "A", "nodes": [[i, i] for i in range(40)], "length_m": 9.0},
        {"label": "B", "nodes": [[i, 40 - i] for i in range(40)], "length_m": 10.5},
    ],
    "recommended": "B",
}


@pytest.fixture()
def prefix(redis_url: str) -> Iterator[str]:
    with scratch_prefix(redis_url, "status") as name:
        yield name


@contextmanager
def _client(settings: Settings, *, fast: bool, window: int) -> Iterator[TestClient]:
    """The app with (``fast``) or without its status route; its rate limiter's clock in a
    window of its own (``window`` windows ahead), so the two apps' budgets never mix."""
    app = create_app(settings)
    if not fast:
        app.router.routes[:] = [r for r in app.router.routes if not isinstance(r, PlanStatusRoute)]
    at = (int(time.time() // settings.rate_limit_window_s) + window + 0.5) * (
        settings.rate_limit_window_s
    )
    with TestClient(app, client=("198.51.100.9", 40000)) as client:
        app.state.limiter.clock = lambda: at
        yield client


@pytest.fixture()
def pair(
    request: pytest.FixtureRequest, redis_url: str, prefix: str
) -> Iterator[tuple[TestClient, TestClient, str]]:
    """(the app, the same app without its status route, a succeeded plan of ``KEY``); reads
    per window ``request.param`` (default 1000)."""
    settings = Settings(
        redis_url=redis_url,
        key_prefix=prefix,
        api_keys=[KEY, OTHER],
        rate_limit_reads=getattr(request, "param", 1000),
        rate_limit_window_s=600,
    )
    with (
        _client(settings, fast=True, window=2) as fast,
        _client(settings, fast=False, window=4) as reference,
    ):
        store = fast.app.state.store  # type: ignore[attr-defined]
        record = store.plans.create("t" * 32, {"terrain_id": "t" * 32}, owner=owner_of_key(KEY))
        assert store.plans.finish(record.id, RESULT, message="done")
        yield fast, reference, record.id


def _same(fast: httpx.Response, reference: httpx.Response) -> dict[str, Any] | None:
    """Assert the two answers agree; the body as JSON (None for a 304)."""
    assert fast.status_code == reference.status_code, (fast.text, reference.text)
    for name in COMPARED:
        assert fast.headers.get(name) == reference.headers.get(name), name
    if fast.status_code == 304:
        assert fast.content == reference.content == b""
        return None
    one, other = fast.json(), reference.json()
    if fast.headers["content-type"] == "application/problem+json":
        # a problem names the request it answers: each request's own id
        assert one.pop("request_id") == fast.headers["x-request-id"]
        assert other.pop("request_id") == reference.headers["x-request-id"]
    else:  # a plan's expires_at is read from its TTL at each request
        assert (one.pop("expires_at") is None) == (other.pop("expires_at") is None)
    assert one == other
    return dict(one)


def _both(
    pair: tuple[TestClient, TestClient, str], path: str, headers: dict[str, str]
) -> tuple[httpx.Response, httpx.Response]:
    fast, reference, _ = pair
    return fast.get(path, headers=headers), reference.get(path, headers=headers)


@pytest.fixture()
def fast_calls(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The paths the fast route answered."""
    calls: list[str] = []
    handle = PlanStatusRoute.handle

    async def counted(self: PlanStatusRoute, scope: Any, receive: Any, send: Any) -> None:
        calls.append(scope["path"])
        await handle(self, scope, receive, send)

    monkeypatch.setattr(PlanStatusRoute, "handle", counted)
    return calls


def test_the_status_route_answers_as_the_fastapi_route(
    pair: tuple[TestClient, TestClient, str], fast_calls: list[str]
) -> None:
    _, _, plan_id = pair
    path = f"/api/v1/plans/{plan_id}"
    key = {"X-API-Key": KEY}

    full = _same(*_both(pair, path, key))
    assert full is not None and full["status"] == "succeeded" and full["result"] == RESULT
    summary = _same(*_both(pair, path + "?result=false", key))
    assert summary is not None and summary["result"] is None
    assert _same(*_both(pair, path + "?result=0", key)) == summary
    assert _same(*_both(pair, path + "?result=true", {"Authorization": f"Bearer {KEY}"})) == full
    fast, _ = _both(pair, path, key)
    etag = fast.headers["etag"]
    assert _same(*_both(pair, path, {**key, "If-None-Match": etag})) is None
    assert _same(*_both(pair, path, {**key, "If-None-Match": f"W/{etag}, x"})) is None
    stale = _same(*_both(pair, path, {**key, "If-None-Match": '"x.1"'}))
    assert stale == full
    assert len(fast_calls) == 8  # each request of the fast app went through the fast route


@pytest.mark.parametrize(
    ("plan", "headers", "status"),
    [
        ("{id}", {"X-API-Key": OTHER}, 404),  # another key's plan
        ("0" * 32, {"X-API-Key": KEY}, 404),  # no such plan
        ("not an id!", {"X-API-Key": KEY}, 404),  # not even an id
        ("{id}", {"X-API-Key": OTHER, "If-None-Match": "*"}, 404),  # a match is no way in
        ("{id}", {}, 401),  # no key
    ],
)
def test_refusals_are_the_same_problem_documents(
    pair: tuple[TestClient, TestClient, str], plan: str, headers: dict[str, str], status: int
) -> None:
    path = f"/api/v1/plans/{plan.format(id=pair[2])}"
    fast, reference = _both(pair, path, headers)
    body = _same(fast, reference)
    assert fast.status_code == status
    assert body is not None and body["status"] == status and body["instance"] == path
    assert fast.headers["content-type"] == "application/problem+json"


@pytest.mark.parametrize("pair", [READS], indirect=True)
def test_the_read_budget_is_spent_the_same(pair: tuple[TestClient, TestClient, str]) -> None:
    """Every kind of status read counts once: with and without If-None-Match (the budget is
    counted in the read's own transaction, the first of the two on a 304), and one for an id
    that is not even an id (no read at all)."""
    plan = f"/api/v1/plans/{pair[2]}"
    key = {"X-API-Key": KEY}
    etag = pair[0].get(plan, headers=key).headers["etag"]
    pair[1].get(plan, headers=key)
    reads = [
        (plan + "?result=false", key),
        (plan, {**key, "If-None-Match": etag}),
        (plan, {**key, "If-None-Match": '"x.1"'}),
        ("/api/v1/plans/not-an-id!", key),
    ]
    for i in range(READS - 1):
        _same(*_both(pair, *reads[i % len(reads)]))
    for path, headers in reads:
        body = _same(*_both(pair, path, headers))
        assert body is not None and body["status"] == 429
        assert body["type"] == "urn:roverpath:problem:rate-limited"


@pytest.mark.parametrize("query", ["?result=yes", "?result=false&extra=1", "?result=maybe"])
def test_queries_it_does_not_take_reach_the_fastapi_route(
    pair: tuple[TestClient, TestClient, str], fast_calls: list[str], query: str
) -> None:
    _same(*_both(pair, f"/api/v1/plans/{pair[2]}{query}", {"X-API-Key": KEY}))
    assert fast_calls == []


def test_its_answers_keep_the_request_id_and_are_counted_under_the_route_template(
    pair: tuple[TestClient, TestClient, str], fast_calls: list[str]
) -> None:
    fast, _, plan_id = pair
    r = fast.get(f"/api/v1/plans/{plan_id}", headers={"X-API-Key": KEY, "X-Request-ID": "abc-1"})
    assert r.status_code == 200 and r.headers["x-request-id"] == "abc-1"
    missing = fast.get("/api/v1/plans/" + "0" * 32, headers={"X-API-Key": KEY})
    assert missing.json()["request_id"] == missing.headers["x-request-id"]
    assert len(fast_calls) == 2
    metrics = fast.get("/metrics").text
    for status in ("200", "404"):
        assert (
            f'roverpath_http_requests_total{{method="GET",route="/api/v1/plans/{{plan_id}}",'
            f'status="{status}"}}'
        ) in metrics
