"""The API's edges over real HTTP: ``roverpath serve`` (uvicorn with api/server.py's limits) in a
process of its own, talked to over raw sockets where a client library would not misbehave.

- no key: 401 before the body is read, ``Expect: 100-continue`` answered 401 without ``100``;
- X-Forwarded-For from 127.0.0.1 is not believed (uvicorn's own proxy handling is off);
- a 1 MB header, 20,000 headers and 150 headers are refused with 431;
- a client that stalls its request head, or its body, is dropped within the timeout;
- the same head limits on the h11 parser (``ROVERPATH_HTTP_PARSER=h11``), and the answers of
  both parsers to a status read the same;
- event streams: 200 open at once hold one pub/sub connection and a bounded number of others,
  all released when the clients leave (while the streams were idle); caps per key and overall.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import re
import time
import uuid
from collections.abc import Iterator
from typing import Any
from urllib.parse import urlsplit

import httpx
import pytest
from edge_helpers import EdgeApi, connect, raw_exchange, serve_api, status_of

from roverpath.client import RoverpathClient

KEY = "k3y-for-the-edge-http-tests-0123"
OTHER = "other-k3y-for-the-edge-http-tests"
AUTH_BUDGET = 3
HEAD_TIMEOUT_S = 2.0
BODY_TIMEOUT_S = 2.0
STREAMS = 200
#: the API process's Redis connections besides its streams' (see the 200-stream test)
OTHERS_BOUND = 32 + 40 + 2


def _queue_without_worker(stack: Any) -> dict[str, str]:
    # plans on a queue nobody consumes stay queued: their streams stay open
    return {**stack.env, "ROVERPATH_QUEUE": f"roverpath-test-idle-{uuid.uuid4().hex[:8]}"}


@pytest.fixture(scope="module")
def keyed_api(stack: Any, tmp_path_factory: pytest.TempPathFactory) -> Iterator[EdgeApi]:
    with serve_api(
        _queue_without_worker(stack),
        tmp_path_factory.mktemp("keyed-api"),
        api_keys=f"{KEY},{OTHER}",
        auth_failures_per_window=str(AUTH_BUDGET),
        rate_limit_window_s="600",
        header_timeout_s=str(HEAD_TIMEOUT_S),
        body_read_timeout_s=str(BODY_TIMEOUT_S),
        max_streams_per_key="3",
        max_streams="5",
        stream_keepalive_s="60",
    ) as api:
        yield api


@pytest.fixture(scope="module")
def stream_api(stack: Any, tmp_path_factory: pytest.TempPathFactory) -> Iterator[EdgeApi]:
    with serve_api(
        _queue_without_worker(stack),
        tmp_path_factory.mktemp("stream-api"),
        max_streams_per_key=str(STREAMS + 50),
        max_streams=str(STREAMS + 100),
        stream_keepalive_s="60",  # idle streams: a disconnect must be seen without a write
    ) as api:
        yield api


def _plans(api: EdgeApi, count: int, key: str | None = None) -> list[str]:
    with RoverpathClient(api.url, api_key=key) as client:
        terrain = client.fractal_terrain(size_m=6.4, nodes=40, hurst=0.8, sigma_m=0.12, seed=7)
        return [
            client.submit_plan(terrain["id"], (1.0, 1.0), (5.0, 5.0))["id"] for _ in range(count)
        ]


# --- authentication before the body ------------------------------------------------------------
def test_no_key_is_refused_before_the_body_and_100_continue_is_not_sent(
    keyed_api: EdgeApi,
) -> None:
    head = (
        "POST /api/v1/terrains HTTP/1.1\r\nHost: x\r\nX-Forwarded-For: 198.51.100.{n}\r\n"
        "Content-Type: multipart/form-data; boundary=b\r\nContent-Length: 209715200\r\n"
        "Expect: 100-continue\r\n{key}\r\n"
    )
    raw, _, closed = raw_exchange(
        keyed_api, head.format(n=1, key="").encode(), read_timeout_s=10, source="127.0.0.4"
    )
    assert status_of(raw) == 401, raw[:300]
    assert b"100 Continue" not in raw
    assert b"application/problem+json" in raw and closed  # answered and closed: body unread
    # the same request with the key: uvicorn sends 100 Continue once the app reads the body
    with_key = head.replace("209715200", "1000").format(n=1, key=f"X-API-Key: {KEY}\r\n").encode()
    with connect(keyed_api, timeout_s=10) as sock:
        sock.sendall(with_key)
        assert sock.recv(100).startswith(b"HTTP/1.1 100 Continue")


def test_a_200_mib_upload_without_a_key_is_answered_while_it_is_still_being_sent(
    keyed_api: EdgeApi,
) -> None:
    """The 401 comes back after the head alone: the server never waits for the body."""
    head = (
        b"POST /api/v1/terrains HTTP/1.1\r\nHost: x\r\n"
        b"Content-Type: application/octet-stream\r\nContent-Length: 209715200\r\n\r\n"
    )
    raw, _, closed = raw_exchange(
        keyed_api, head + b"\0" * 65536, read_timeout_s=10, source="127.0.0.5"
    )
    assert status_of(raw) == 401 and closed


def test_x_forwarded_for_from_a_local_peer_buys_no_fresh_auth_budget(keyed_api: EdgeApi) -> None:
    """uvicorn trusts X-Forwarded-For from 127.0.0.1 by default; `roverpath serve` turns that
    off, and ROVERPATH_TRUSTED_PROXIES is empty here."""
    with httpx.Client(transport=httpx.HTTPTransport(local_address="127.0.0.3")) as client:
        codes = []
        for i in range(AUTH_BUDGET + 2):
            r = client.get(
                f"{keyed_api.url}/api/v1/presets",
                headers={"X-API-Key": "wrong-wrong-wrong", "X-Forwarded-For": f"203.0.113.{i}"},
            )
            codes.append(r.status_code)
        assert codes == [401] * AUTH_BUDGET + [429, 429]
        # the address is now blocked for the window, even with the right key
        r = client.get(f"{keyed_api.url}/api/v1/presets", headers={"X-API-Key": KEY})
        assert r.status_code == 429 and int(r.headers["retry-after"]) > 0


# --- heads: size, count, time ------------------------------------------------------------------
def test_a_megabyte_header_is_refused_with_431(stack: Any) -> None:
    api = _stack_api(stack)
    data = b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * (1 << 20) + b"\r\n\r\n"
    raw, _, closed = raw_exchange(api, data, read_timeout_s=10)
    assert status_of(raw) == 431 and closed, raw[:200]
    assert b"ROVERPATH_MAX_HEADER_BYTES" in raw


def test_twenty_thousand_headers_are_refused_with_431(stack: Any) -> None:
    api = _stack_api(stack)
    fields = b"".join(b"h%d: v\r\n" % i for i in range(20_000))
    raw, _, closed = raw_exchange(api, b"GET /healthz HTTP/1.1\r\nHost: x\r\n" + fields + b"\r\n")
    assert status_of(raw) == 431 and closed, raw[:200]


def test_more_headers_than_the_count_limit_is_431_problem(stack: Any) -> None:
    api = _stack_api(stack)
    fields = b"".join(b"h%d: v\r\n" % i for i in range(150))
    raw, _, _ = raw_exchange(api, b"GET /healthz HTTP/1.1\r\nHost: x\r\n" + fields + b"\r\n")
    assert status_of(raw) == 431
    body = json.loads(raw.split(b"\r\n\r\n", 1)[1])
    assert body["type"] == "urn:roverpath:problem:headers-too-large"
    assert "ROVERPATH_MAX_HEADER_COUNT" in body["detail"]


def test_a_client_that_stalls_its_head_is_dropped_within_the_timeout(keyed_api: EdgeApi) -> None:
    raw, waited, closed = raw_exchange(
        keyed_api, b"GET /healthz HTTP/1.1\r\nHost: x\r\n", read_timeout_s=HEAD_TIMEOUT_S + 10
    )
    assert closed and waited < HEAD_TIMEOUT_S + 5
    assert status_of(raw) == 408
    # one that connects and says nothing is closed too
    _, waited, closed = raw_exchange(keyed_api, b"", read_timeout_s=HEAD_TIMEOUT_S + 10)
    assert closed and waited < HEAD_TIMEOUT_S + 5


def test_a_client_that_stalls_its_body_gets_408_and_is_dropped(keyed_api: EdgeApi) -> None:
    head = (
        f"POST /api/v1/terrains HTTP/1.1\r\nHost: x\r\nX-API-Key: {OTHER}\r\n"
        "Content-Type: multipart/form-data; boundary=b\r\nContent-Length: 100000\r\n\r\n"
        '--b\r\nContent-Disposition: form-data; name="file"; filename="dem.npy"\r\n\r\n\x93NU'
    )
    raw, waited, closed = raw_exchange(keyed_api, head.encode(), read_timeout_s=BODY_TIMEOUT_S + 10)
    assert closed and waited < BODY_TIMEOUT_S + 5
    assert status_of(raw) == 408, raw[:300]
    assert b"ROVERPATH_BODY_READ_TIMEOUT_S" in raw


@pytest.fixture(scope="module")
def h11_api(stack: Any, tmp_path_factory: pytest.TempPathFactory) -> Iterator[EdgeApi]:
    with serve_api(
        stack.env,
        tmp_path_factory.mktemp("h11-api"),
        http_parser="h11",
        header_timeout_s=str(HEAD_TIMEOUT_S),
    ) as api:
        yield api


def test_the_h11_parser_keeps_the_head_limits(h11_api: EdgeApi) -> None:
    data = b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * (1 << 20) + b"\r\n\r\n"
    raw, _, closed = raw_exchange(h11_api, data, read_timeout_s=10)
    assert status_of(raw) == 431 and closed and b"ROVERPATH_MAX_HEADER_BYTES" in raw, raw[:200]
    raw, waited, closed = raw_exchange(
        h11_api, b"GET /healthz HTTP/1.1\r\nHost: x\r\n", read_timeout_s=HEAD_TIMEOUT_S + 10
    )
    assert closed and waited < HEAD_TIMEOUT_S + 5 and status_of(raw) == 408


def _status_read(api: EdgeApi, plan_id: str, extra: str = "") -> tuple[int, dict[str, str], bytes]:
    """One keep-alive exchange of GET /api/v1/plans/{id} over a raw socket, twice on the same
    connection: (status, headers without the request id and date, body) of the second."""
    request = f"GET /api/v1/plans/{plan_id} HTTP/1.1\r\nHost: x\r\n{extra}\r\n".encode()
    with connect(api, timeout_s=10) as sock:
        answers = []
        buffer = b""
        for _ in range(2):
            sock.sendall(request)
            while b"\r\n\r\n" not in buffer:
                buffer += sock.recv(65536)
            head, buffer = buffer.split(b"\r\n\r\n", 1)
            lines = head.decode("latin-1").split("\r\n")
            headers = dict(line.lower().split(": ", 1) for line in lines[1:])
            length = int(headers.get("content-length", "0"))
            while len(buffer) < length:
                buffer += sock.recv(65536)
            body, buffer = buffer[:length], buffer[length:]
            answers.append((int(lines[0].split()[1]), headers, body))
    status, headers, body = answers[1]
    for name in ("x-request-id", "date"):
        headers.pop(name, None)
    return status, headers, body


def test_both_parsers_answer_a_status_read_alike(h11_api: EdgeApi, stack: Any) -> None:
    fast = _stack_api(stack)
    (plan,) = _plans(fast, 1)
    with RoverpathClient(fast.url) as client:
        assert client.wait(plan, timeout_s=120)["status"] == "succeeded"
    for extra in ("", "If-None-Match: *\r\n", "X-Request-ID: not one we take!\r\n"):
        assert _status_read(fast, plan, extra) == _status_read(h11_api, plan, extra)


# --- event streams -----------------------------------------------------------------------------
async def _open_stream(
    api: EdgeApi, plan_id: str, key: str | None = None
) -> tuple[int, bytes, asyncio.StreamReader, asyncio.StreamWriter]:
    reader, writer = await asyncio.open_connection(api.host, api.port)
    extra = f"X-API-Key: {key}\r\n" if key else ""
    writer.write(
        f"GET /api/v1/plans/{plan_id}/events HTTP/1.1\r\nHost: x\r\n"
        f"Accept: text/event-stream\r\n{extra}\r\n".encode()
    )
    await writer.drain()
    head = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), 60)
    status = status_of(head)
    seen = b""
    if status == 200:
        while b"event: progress" not in seen:
            seen += await asyncio.wait_for(reader.read(4096), 60)
    else:
        seen = await asyncio.wait_for(reader.read(4096), 10)
    return status, head + seen, reader, writer


async def _close(writer: asyncio.StreamWriter) -> None:
    writer.close()
    with contextlib.suppress(ConnectionError):
        await writer.wait_closed()


def _subscribers(api: EdgeApi, redis_url: str) -> list[dict[str, str]]:
    return [c for c in api.redis_clients(redis_url, events=True) if int(c.get("sub", 0)) > 0]


def _wait(check: Any, timeout_s: float, what: str) -> Any:
    deadline = time.monotonic() + timeout_s
    while True:
        value = check()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} did not happen within {timeout_s:g} s")
        time.sleep(0.1)


def test_two_hundred_streams_share_one_pubsub_connection_and_release_it(
    stream_api: EdgeApi, stack: Any
) -> None:
    plans = _plans(stream_api, 20)
    redis_port = urlsplit(stack.redis_url).port or 6379
    figures: dict[str, int] = {}

    def count(tag: str) -> None:
        figures[f"streams_{tag}"] = len(stream_api.redis_clients(stack.redis_url, events=True))
        figures[f"others_{tag}"] = len(stream_api.redis_clients(stack.redis_url, events=False))
        figures[f"sockets_{tag}"] = stream_api.redis_sockets(redis_port)

    async def scenario() -> None:
        count("before")
        for round_ in ("first", "second"):
            opened = await asyncio.gather(
                *(_open_stream(stream_api, plans[i % len(plans)]) for i in range(STREAMS))
            )
            assert [s for s, *_ in opened] == [200] * STREAMS
            count(f"open_{round_}")
            # one pub/sub connection for all 200 streams, one channel per plan
            subs = _subscribers(stream_api, stack.redis_url)
            assert len(subs) == 1 and int(subs[0]["sub"]) == len(plans), subs
            await asyncio.gather(*(_close(w) for *_, w in opened))
            # the streams were idle (keep-alive 60 s): the disconnects are seen without a write
            _wait(
                lambda: not stream_api.redis_clients(stack.redis_url, events=True),
                15,
                "the streams' connections closing",
            )
            count(f"after_{round_}")

    asyncio.run(scenario())
    print("redis connections of the API process:", figures)
    assert figures["streams_before"] == 0
    for round_ in ("first", "second"):
        # while open: the streams hold the pub/sub connection and at most 8 pooled reads; the
        # process as a whole at most those, the limiter's 32, the request thread pool's 40
        # (store) and the reaper thread's own
        assert 1 <= figures[f"streams_open_{round_}"] <= 1 + 8, figures
        assert figures[f"others_open_{round_}"] <= OTHERS_BOUND, figures
        assert figures[f"sockets_open_{round_}"] < STREAMS // 2, figures
        # after the clients left: the streams hold nothing (their baseline, 0); what else the
        # process holds are its request pools, bounded as above whatever the number of streams,
        # and every socket it has to Redis is one of those (plus a few of Celery's)
        assert figures[f"streams_after_{round_}"] == 0, figures
        assert figures[f"others_after_{round_}"] <= OTHERS_BOUND, figures
        assert figures[f"sockets_after_{round_}"] <= figures[f"others_after_{round_}"] + 10


def test_streams_are_capped_per_key_and_per_process(keyed_api: EdgeApi, stack: Any) -> None:
    mine = _plans(keyed_api, 2, key=KEY)
    theirs = _plans(keyed_api, 1, key=OTHER)

    async def scenario() -> None:
        held = [await _open_stream(keyed_api, mine[i % 2], KEY) for i in range(3)]
        assert [s for s, *_ in held] == [200, 200, 200]
        status, raw, _, w = await _open_stream(keyed_api, mine[0], KEY)
        await _close(w)
        assert status == 429 and b"retry-after" in raw.lower(), raw[:400]
        assert b"ROVERPATH_MAX_STREAMS_PER_KEY" in raw
        # the other key has its own budget, up to the process's cap of 5
        held += [await _open_stream(keyed_api, theirs[0], OTHER) for _ in range(2)]
        assert [s for s, *_ in held[3:]] == [200, 200]
        status, raw, _, w = await _open_stream(keyed_api, theirs[0], OTHER)
        await _close(w)
        assert status == 503 and b"ROVERPATH_MAX_STREAMS" in raw, raw[:400]
        # a client that leaves gives its slot back (the stream was idle)
        await _close(held.pop(0)[3])
        deadline = time.monotonic() + 10
        while True:
            status, _, _, w = await _open_stream(keyed_api, mine[0], KEY)
            if status == 200:
                held.append((status, b"", _, w))
                break
            await _close(w)
            assert time.monotonic() < deadline, "the slot was not given back"
            await asyncio.sleep(0.2)
        await asyncio.gather(*(_close(w) for *_, w in held))

    asyncio.run(scenario())
    _wait(lambda: not _subscribers(keyed_api, stack.redis_url), 15, "unsubscribing")


# --- helpers -----------------------------------------------------------------------------------
def _stack_api(stack: Any) -> EdgeApi:
    """The session's own API (started by conftest.py with ``roverpath serve``)."""
    parts = urlsplit(stack.base_url)
    return EdgeApi(
        url=stack.base_url,
        host=parts.hostname or "127.0.0.1",
        port=parts.port or 80,
        pid=0,
        key_prefix=stack.key_prefix,
        log=stack.logs / "api.log",
    )


# --- the docs pages ----------------------------------------------------------------------------
@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_the_docs_load_every_script_and_stylesheet_from_the_api_itself(
    stack: Any, page: str
) -> None:
    with httpx.Client(base_url=stack.base_url, timeout=30) as client:
        html = client.get(page)
        assert html.status_code == 200 and html.headers["x-frame-options"] == "DENY"
        urls = re.findall(r'<(?:script|link)[^>]*?(?:src|href)="([^"]+)"', html.text)
        assert any(u.endswith(".js") for u in urls), urls
        for url in urls:
            parts = urlsplit(url)
            assert not parts.scheme and not parts.netloc, f"{page} loads {url} from elsewhere"
            asset = client.get(url)
            assert asset.status_code == 200, url
            assert asset.headers["x-content-type-options"] == "nosniff"
        # the page's own spec URL answers too, so the page renders offline
        assert client.get("/openapi.json").status_code == 200
