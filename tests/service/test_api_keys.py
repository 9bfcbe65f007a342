"""With ROVERPATH_API_KEYS set, every /api/v1 request needs a key; health checks never do."""

from __future__ import annotations

import warnings
from typing import Any

from service_helpers import assert_problem

from roverpath.api.app import create_app
from roverpath.settings import Settings

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

KEY = "k3y-for-the-tests-0123456789"


def test_requests_without_a_matching_key_are_401_and_health_stays_open() -> None:
    settings = Settings(
        api_keys=[KEY],
        cors_origins=["https://ops.example"],
        rate_limit_reads=0,
        rate_limit_writes=0,
    )
    app = create_app(settings)
    with TestClient(app) as client:
        body = assert_problem(client.get("/api/v1/presets"), 401, mentions="X-API-Key")
        assert body["title"] == "Unauthorized"
        assert_problem(client.get("/api/v1/presets", headers={"X-API-Key": "wrong"}), 401)
        assert client.get("/api/v1/presets", headers={"X-API-Key": KEY}).status_code == 200
        bearer = client.get("/api/v1/presets", headers={"Authorization": f"Bearer {KEY}"})
        assert bearer.status_code == 200
        assert client.get("/healthz").status_code == 200
        assert client.get("/openapi.json").status_code == 200
        preflight = client.options(
            "/api/v1/plans",
            headers={
                "Origin": "https://ops.example",
                "Access-Control-Request-Method": "POST",
            },
        )
        assert preflight.headers["access-control-allow-origin"] == "https://ops.example"


def test_readyz_is_503_with_no_worker_and_an_unreachable_store_is_503(stack: Any) -> None:
    from roverpath.devstack import free_port

    lonely = Settings(redis_url=stack.redis_url, key_prefix="roverpath-test-no-workers")
    with TestClient(create_app(lonely)) as client:
        r = client.get("/readyz")
        assert r.status_code == 503
        assert r.json()["workers"] == 0 and "roverpath worker" in r.json()["detail"]
    gone = Settings(redis_url=f"redis://127.0.0.1:{free_port()}/0")
    with TestClient(create_app(gone)) as client:
        assert client.get("/readyz").status_code == 503
        body = assert_problem(client.get("/api/v1/plans/" + "0" * 32), 503, mentions="REDIS_URL")
        assert body["type"] == "urn:roverpath:problem:store-unavailable"
