"""The API's edges in the app itself (TestClient on the real Redis): the key gate and its
failed-auth budget, trusted proxies, key names, security headers, /readyz without a key, and
the settings that refuse unsafe values."""

from __future__ import annotations

import re
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest
import redis
from pydantic import ValidationError
from service_helpers import assert_problem, scratch_prefix

from roverpath.api.app import create_app
from roverpath.settings import Settings

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

KEY = "k3y-for-the-edge-tests-0123456789"
OTHER = "another-k3y-for-the-edge-tests-xyz"
BUDGET = 4


@pytest.fixture()
def prefix(redis_url: str) -> Iterator[str]:
    with scratch_prefix(redis_url, "edges") as name:
        yield name


@contextmanager
def _client(settings: Settings, peer: str = "198.51.100.7") -> Iterator[TestClient]:
    """The app from ``peer``, its rate limiter's clock fixed mid-way through a window that has
    not begun yet: every count of a test is in one window, wherever the real clock is (a
    budget spent across a window boundary would start again half-way through a test)."""
    window = settings.rate_limit_window_s
    at = (int(time.time() // window) + 2) * window + 0.5 * window
    with TestClient(create_app(settings), client=(peer, 40000)) as client:
        client.app.state.limiter.clock = lambda: at  # type: ignore[attr-defined]
        yield client


def _settings(redis_url: str, prefix: str, **extra: Any) -> Settings:
    values: dict[str, Any] = {
        "redis_url": redis_url,
        "key_prefix": prefix,
        "api_keys": [KEY, OTHER],
        "auth_failures_per_window": BUDGET,
        "rate_limit_window_s": 600,
    }
    values.update(extra)
    return Settings(**values)


def test_the_gate_answers_the_dependencys_401_and_closes_the_connection(
    redis_url: str, prefix: str
) -> None:
    with _client(_settings(redis_url, prefix)) as client:
        r = client.get("/api/v1/presets")
        body = assert_problem(r, 401, mentions="X-API-Key")
        assert body == {
            "type": "about:blank",
            "title": "Unauthorized",
            "status": 401,
            "detail": body["detail"],
            "instance": "/api/v1/presets",
            "request_id": r.headers["x-request-id"],
        }
        assert r.headers["www-authenticate"] == 'Bearer realm="roverpath"'
        assert r.headers["connection"] == "close"
        assert client.get("/api/v1/presets", headers={"X-API-Key": KEY}).status_code == 200
        bearer = {"Authorization": f"Bearer {OTHER}"}
        assert client.get("/api/v1/presets", headers=bearer).status_code == 200
        # ownership still per key: OTHER does not see KEY's terrain
        made = client.post(
            "/api/v1/terrains/fractal",
            json={"size_m": 6.4, "nodes": 40, "seed": 3},
            headers={"X-API-Key": KEY},
        )
        assert made.status_code == 201, made.text
        tid = made.json()["id"]
        assert client.get(f"/api/v1/terrains/{tid}", headers={"X-API-Key": KEY}).is_success
        assert client.get(f"/api/v1/terrains/{tid}", headers=bearer).status_code == 404


def test_failed_auths_past_the_budget_block_the_address_even_with_the_right_key(
    redis_url: str, prefix: str
) -> None:
    settings = _settings(redis_url, prefix)
    with _client(settings, "198.51.100.8") as client, _client(settings, "198.51.100.9") as other:
        wrong = {"X-API-Key": "wrong" * 4}
        for _ in range(BUDGET):
            assert client.get("/api/v1/plans", headers=wrong).status_code == 401
        r = client.get("/api/v1/plans", headers=wrong)
        body = assert_problem(r, 429, mentions="ROVERPATH_AUTH_FAILURES_PER_WINDOW")
        assert body["type"] == "urn:roverpath:problem:too-many-auth-failures"
        assert r.headers["retry-after"] == "300"  # the clock is half-way through the window
        # the right key from the blocked address: refused too (a right guess looks like a wrong one)
        assert_problem(client.get("/api/v1/plans", headers={"X-API-Key": KEY}), 429)
        # a wrong key on /readyz counts the same
        assert client.get("/readyz", headers={"X-API-Key": "nope"}).status_code == 429
        # another address is not affected
        assert other.get("/api/v1/plans", headers={"X-API-Key": KEY}).status_code == 200


def test_forwarded_headers_from_an_untrusted_peer_are_ignored(redis_url: str, prefix: str) -> None:
    """Rotating X-Forwarded-For (or Forwarded) does not buy a fresh budget."""
    with _client(_settings(redis_url, prefix), "127.0.0.1") as client:
        codes = [
            client.get(
                "/api/v1/plans",
                headers={
                    "X-API-Key": "wrong-wrong-wrong",
                    "X-Forwarded-For": f"203.0.113.{i}",
                    "Forwarded": f"for=203.0.113.{i}",
                },
            ).status_code
            for i in range(BUDGET + 3)
        ]
    assert codes == [401] * BUDGET + [429] * 3


def test_a_trusted_proxy_passes_on_the_client_address(redis_url: str, prefix: str) -> None:
    settings = _settings(redis_url, prefix, trusted_proxies=["10.0.0.0/8"])
    with _client(settings, "10.1.2.3") as proxy:
        wrong = {"X-API-Key": "wrong-wrong-wrong"}
        # each client behind the proxy has its own budget ...
        for i in range(BUDGET + 2):
            r = proxy.get("/api/v1/plans", headers={**wrong, "X-Forwarded-For": f"192.0.2.{i}"})
            assert r.status_code == 401
        # ... and a client cannot pick its address: the proxy appends the one it saw, and the
        # rightmost address that is not a trusted proxy is the client
        for i in range(BUDGET + 1):
            forged = f"192.0.2.{100 + i}, 192.0.2.250, 10.9.9.9"
            r = proxy.get("/api/v1/plans", headers={**wrong, "X-Forwarded-For": forged})
        assert r.status_code == 429
        # the Forwarded header (RFC 7239) the same way
        codes = [
            proxy.get(
                "/api/v1/plans", headers={**wrong, "Forwarded": f'for="[2001:db8::{i}]:443"'}
            ).status_code
            for i in range(1, 4)
        ]
        assert codes == [401, 401, 401]


def test_nothing_a_request_sends_reaches_a_key_name(redis_url: str, prefix: str) -> None:
    settings = _settings(redis_url, prefix, api_keys=[], trusted_proxies=["10.0.0.0/8"])
    hostile = [b"x:y*{evil}", b"a" * 300, b"::ffff:1.2.3.4", b"1.2.3.4\tfoo", "ünï".encode()]
    with _client(settings, "10.0.0.1") as client:
        for value in hostile:
            client.get("/api/v1/presets", headers={"X-Forwarded-For": value})
        client.get("/api/v1/presets", headers={"Forwarded": 'for="_hidden";proto=https'})
    store = redis.Redis.from_url(redis_url)
    try:
        names = [k.decode() for k in store.scan_iter(match=f"{prefix}:rate:*", count=500)]
    finally:
        store.close()
    assert names, "no rate-limit counters were written"
    pattern = re.compile(rf"^{re.escape(prefix)}:rate:(read|write|authfail):[a-z0-9-]{{1,64}}:\d+$")
    assert all(pattern.match(n) for n in names), names


def test_every_answer_says_nosniff_and_pages_may_not_be_framed(redis_url: str, prefix: str) -> None:
    with _client(_settings(redis_url, prefix, api_keys=[])) as client:
        for path in ("/healthz", "/api/v1/presets", "/openapi.json", "/nowhere"):
            r = client.get(path)
            assert r.headers["x-content-type-options"] == "nosniff", path
            assert r.headers["referrer-policy"] == "no-referrer", path
        for path in ("/docs", "/redoc"):
            r = client.get(path)
            assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
            assert r.headers["x-frame-options"] == "DENY"
            csp = r.headers["content-security-policy"]
            assert "frame-ancestors 'none'" in csp and "script-src 'self'" in csp
            assert "unsafe-inline" not in csp.split("script-src", 1)[1].split(";", 1)[0]
            assert r.headers["x-content-type-options"] == "nosniff"


def test_readyz_names_workers_only_for_a_valid_key(stack: Any) -> None:
    # the test stack's own Redis and prefix, so its worker's heartbeat is seen
    settings = Settings(redis_url=stack.redis_url, key_prefix=stack.key_prefix, api_keys=[KEY])
    with _client(settings, "198.51.100.20") as client:
        plain = client.get("/readyz")
        assert plain.status_code == 200, plain.text
        assert plain.json()["ready"] is True and plain.json()["workers"] >= 1
        assert "worker_names" not in plain.json()
        keyed = client.get("/readyz", headers={"X-API-Key": KEY})
        assert stack.worker_name in keyed.json()["worker_names"]
        assert_problem(client.get("/readyz", headers={"X-API-Key": "wrong-key"}), 401)


@pytest.mark.parametrize(
    ("values", "mentions"),
    [
        ({"trusted_proxies": "0.0.0.0/0"}, "must not trust every address"),
        ({"trusted_proxies": "::/0"}, "must not trust every address"),
        ({"trusted_proxies": "proxy.internal"}, "IP addresses or CIDRs"),
        ({"max_streams_per_key": 50, "max_streams": 10}, "must not exceed"),
        ({"max_header_bytes": 100}, "greater than or equal"),
        ({"body_read_timeout_s": 0}, "greater than 0"),
    ],
)
def test_unsafe_edge_settings_are_refused(values: dict[str, Any], mentions: str) -> None:
    with pytest.raises(ValidationError, match=mentions):
        Settings(**values)


def test_trusted_proxies_read_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROVERPATH_TRUSTED_PROXIES", "10.0.0.0/8, 192.168.1.5")
    assert Settings().trusted_proxies == ["10.0.0.0/8", "192.168.1.5"]
