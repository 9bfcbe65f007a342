"""The status read's lean script call (roverpath/store/script_link.py) against redis-py's.

On real Redis servers: the same replies as redis-py's script object for every plan state the
probe reads; a password, a user and a database from the URL; NOSCRIPT after the server lost
its scripts; a restart of the server under kept connections; a server that is down or does
not answer (redis-py's exceptions, so the API's 503 handling holds); a burst bounded by the
connection limit. Servers the tests stop or restart are private ones, started here.
"""

from __future__ import annotations

import asyncio
import socket
import subprocess
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import redis
from service_helpers import scratch_prefix

from roverpath.devstack import (
    find_redis_server,
    free_port,
    redis_answers,
    start_redis_server,
    stop_process,
)
from roverpath.store import Store
from roverpath.store.plan_reads import PROBE_SCRIPT, PlanReads
from roverpath.store.script_link import ScriptLink, link_address, script_link_for

REQUEST = {"terrain_id": "t" * 32, "start_m": [1.0, 1.0], "goal_m": [2.0, 2.0]}
RESULT = {"candidates": [{"label": "A", "nodes": [[0, 0], [1, 1]]}], "recommended": "A"}


def _link(url: str, **options: Any) -> ScriptLink:
    link = script_link_for(
        url,
        PROBE_SCRIPT,
        connect_timeout_s=options.pop("connect_timeout_s", 2.0),
        socket_timeout_s=options.pop("socket_timeout_s", 5.0),
        max_connections=options.pop("max_connections", 8),
        **options,
    )
    assert link is not None
    return link


def _probe_args(reads: PlanReads, plan_id: str) -> tuple[list[Any], list[Any]]:
    key = reads.keys.plan(plan_id)
    return [key, reads.keys.operator_paths(plan_id), key], ["", "version"]


@pytest.fixture()
def private_redis(tmp_path: Path) -> Iterator[tuple[str, subprocess.Popen[bytes], int]]:
    binary = find_redis_server()
    assert binary is not None, "no redis-server"
    port = free_port()
    process = start_redis_server(binary, port, tmp_path / "redis", persistent=False)
    yield f"redis://127.0.0.1:{port}/0", process, port
    stop_process(process)


def test_urls_it_serves_and_those_it_leaves_to_redis_py() -> None:
    a = link_address("redis://user:secret@10.0.0.2:6390/3")
    assert a is not None
    assert (a.host, a.port, a.db, a.username, a.password) == ("10.0.0.2", 6390, 3, "user", "secret")
    unix = link_address("unix:///run/redis.sock?db=2")
    assert unix is not None and (unix.path, unix.db, unix.host) == ("/run/redis.sock", 2, None)
    assert link_address("rediss://h:6380/0") is None  # TLS: redis-py's script
    reads = PlanReads.from_url(
        "rediss://h:6380/0", key_prefix="x", connect_timeout_s=1, socket_timeout_s=1
    )
    assert reads.probe_link is None and reads._probe is reads.probe_script


def test_the_link_answers_as_redis_pys_script_for_every_plan_state(redis_url: str) -> None:
    with scratch_prefix(redis_url, "link") as prefix:
        store = Store.from_url(redis_url, key_prefix=prefix)
        running = store.plans.create("t" * 32, REQUEST, owner="a")
        done = store.plans.create("t" * 32, REQUEST, owner="")
        assert store.plans.finish(done.id, RESULT, message="done")
        assert store.operator_paths.create(done.id, {"waypoints": []}, max_paths=4)
        ids = [running.id, done.id, "0" * 32]
        store.close()

        async def both() -> list[tuple[Any, Any]]:
            reads = PlanReads.from_url(
                redis_url, key_prefix=prefix, connect_timeout_s=2, socket_timeout_s=5
            )
            assert reads.probe_link is not None and reads._probe is reads.probe_link
            try:
                out = []
                for plan_id in ids:
                    keys, args = _probe_args(reads, plan_id)
                    out.append(
                        (
                            await reads.probe_link(keys=keys, args=args),
                            await reads.probe_script(keys=keys, args=args),
                        )
                    )
                    # and with a rate-limit hit counted: the count goes up by one each
                    counter = f"{prefix}:test-counter"
                    hit_keys, hit_args = [*keys[:2], counter], ["60", "version"]
                    first = await reads.probe_link(keys=hit_keys, args=hit_args)
                    second = await reads.probe_script(keys=hit_keys, args=hit_args)
                    assert second[0] == first[0] + 1 and first[1:] == second[1:]
                return out
            finally:
                await reads.aclose()

        pairs = asyncio.run(both())
    for lean, reference in pairs:
        assert lean == reference
    assert pairs[0][0][1] == b"a" and pairs[0][0][3:] == [b"queued", None]
    assert pairs[1][0][3:] == [b"succeeded", b"1"]  # with its operator paths' version
    assert pairs[2][0] == [None, None, None, None, None]  # no such plan


def test_password_user_and_database_come_from_the_url(tmp_path: Path) -> None:
    binary = find_redis_server()
    assert binary is not None
    port = free_port()
    process = subprocess.Popen(
        [
            binary,
            "--port",
            str(port),
            "--bind",
            "127.0.0.1",
            "--save",
            "",
            "--appendonly",
            "no",
            "--requirepass",
            "s3cret",
            "--dir",
            str(tmp_path),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        url = f"redis://:s3cret@127.0.0.1:{port}/3"
        for _ in range(200):
            if redis_answers(url):
                break
            threading.Event().wait(0.05)
        client = redis.Redis.from_url(url)
        client.hset("p:plan:x", mapping={"owner": "o", "version": 7, "status": "queued"})
        client.close()

        async def read(link: ScriptLink) -> Any:
            try:
                return await link(keys=["p:plan:x", "p:none", "p:plan:x"], args=["", "v"])
            finally:
                await link.aclose()

        assert asyncio.run(read(_link(url))) == [None, b"o", b"7", b"queued", None]
        # a wrong password is a connection error naming the refusal, as with redis-py
        with pytest.raises(redis.ConnectionError, match="AUTH"):
            asyncio.run(read(_link(f"redis://:wrong@127.0.0.1:{port}/3")))
        # the same key in database 0 does not exist
        assert asyncio.run(read(_link(f"redis://:s3cret@127.0.0.1:{port}/0")))[1:4] == [None] * 3
    finally:
        stop_process(process)


def test_noscript_and_a_restart_under_kept_connections_are_recovered(
    private_redis: tuple[str, subprocess.Popen[bytes], int], tmp_path: Path
) -> None:
    url, process, port = private_redis
    client = redis.Redis.from_url(url)
    client.hset("k:plan", mapping={"owner": "", "version": 1, "status": "running"})

    async def calls() -> list[Any]:
        link = _link(url)
        try:
            out = [await link(keys=["k:plan", "k:paths", "k:plan"], args=["", "v"])]
            client.script_flush()  # the server forgets the script: NOSCRIPT, then loaded again
            out.append(await link(keys=["k:plan", "k:paths", "k:plan"], args=["", "v"]))
            # a restart: the kept connection is dead and the new server has no scripts
            stop_process(process)
            binary = find_redis_server()
            assert binary is not None
            restarted = start_redis_server(binary, port, tmp_path / "again", persistent=False)
            try:
                again = redis.Redis.from_url(url)
                again.hset("k:plan", mapping={"owner": "", "version": 2, "status": "running"})
                again.close()
                out.append(await link(keys=["k:plan", "k:paths", "k:plan"], args=["", "v"]))
                assert link.open_connections == 1
            finally:
                stop_process(restarted)
            return out
        finally:
            await link.aclose()

    first, after_flush, after_restart = asyncio.run(calls())
    client.close()
    assert first == after_flush == [None, b"", b"1", b"running", None]
    assert after_restart == [None, b"", b"2", b"running", None]


def test_a_server_that_is_down_or_silent_raises_redis_pys_errors() -> None:
    port = free_port()  # nothing listens there

    async def call(link: ScriptLink) -> Any:
        try:
            return await link(keys=["a", "b", "a"], args=["", "v"])
        finally:
            await link.aclose()

    with pytest.raises(redis.ConnectionError):
        asyncio.run(call(_link(f"redis://127.0.0.1:{port}/0")))
    # a server that accepts and never answers: a timeout after the answer timeout
    silent = socket.socket()
    silent.bind(("127.0.0.1", 0))
    silent.listen(8)
    try:
        link = _link(f"redis://127.0.0.1:{silent.getsockname()[1]}/0", socket_timeout_s=0.3)
        with pytest.raises(redis.TimeoutError):
            asyncio.run(call(link))
        assert link.open_connections == 0  # the connection with an unread reply is closed
    finally:
        silent.close()


def test_a_burst_is_bounded_by_the_connection_limit_and_every_reply_is_its_own(
    private_redis: tuple[str, subprocess.Popen[bytes], int],
) -> None:
    url, _, _ = private_redis
    client = redis.Redis.from_url(url)
    for i in range(50):
        client.hset(f"b:plan:{i}", mapping={"owner": f"o{i}", "version": i, "status": "queued"})
    client.close()

    async def burst() -> tuple[list[Any], int]:
        link = _link(url, max_connections=3)
        peak = 0

        async def one(i: int) -> Any:
            nonlocal peak
            reply = await link(keys=[f"b:plan:{i}", "b:none", f"b:plan:{i}"], args=["", "v"])
            peak = max(peak, link.open_connections)
            return reply

        try:
            return list(await asyncio.gather(*(one(i % 50) for i in range(300)))), peak
        finally:
            await link.aclose()

    replies, peak = asyncio.run(burst())
    assert peak <= 3
    for i, reply in enumerate(replies):
        assert reply == [None, f"o{i % 50}".encode(), str(i % 50).encode(), b"queued", None]
