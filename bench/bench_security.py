"""Security probe: what one API key can do to the service and to the other keys.

Starts its own stack (private Redis, the API as ``roverpath serve``, one Celery worker of two pool
processes) with two API keys, A and B, and attacks it from outside over HTTP, the way an
outside probe would. Each section prints what it tried and what came back; docs/operations.md
("Threat model") quotes the figures.

1. Uploads that try to read server files: the hostile family of tests/terrain/hostile_labels.py
   aimed at a file of random bytes, at ``/etc/passwd`` and at the API's ``/proc/<pid>/environ``
   (which holds the keys): how many were stored, whether any answer held a byte of a target.
2. Heavy uploads and generated terrains: API-process CPU seconds and resident-memory growth for
   a large CSV upload and for ``POST /terrains/fractal {"nodes": 2048}``; and the latency of key
   B's ``GET`` while key A sends four such uploads at once.
3. Work per key: the probe's plan (26 candidates, 500 samples, ``dt_s`` 1e-4, ``max_drive_s``
   3600, ``speed_m_s`` 0.005); how many plans key A may have active; how soon key B's demo plan
   leaves ``queued`` while key A's long plans hold both pool processes; how soon the pool goes
   quiet after ``DELETE``.
4. Refuse before reading: the answer to the head of a 200 MiB upload without a key, with and
   without ``Expect: 100-continue``.
5. Event streams: 60 streams of key A on one plan, how many are accepted, and the API's Redis
   connections while they are open and after they close.
6. The rest: a 1 MB header, 20,000 headers, a client that sends half a request head and waits,
   the security headers, /docs' assets, and what /readyz tells a caller without a key.
7. The failed-key budget, also with a rotating ``X-Forwarded-For`` (which must not help).

``python -m bench security`` runs it (a few minutes on a 2-core machine).
"""

from __future__ import annotations

import concurrent.futures
import os
import secrets
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

from bench.bench_service import Service, cpu_by_pid

sys.path.insert(0, str(Path(__file__).parents[1] / "tests" / "terrain"))
from hostile_labels import hostile_uploads

KEY_A = "probe-key-a-" + secrets.token_hex(12)
KEY_B = "probe-key-b-" + secrets.token_hex(12)
CLK_TCK = os.sysconf("SC_CLK_TCK")


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process and its reaped children (/proc/PID/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    utime, stime, cutime, cstime = (int(v) for v in fields[11:15])
    return (utime + stime + cutime + cstime) / CLK_TCK


def _own_cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def _rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return 0.0


def probe_uploads(service: Service, workdir: Path) -> None:
    secret = workdir / "secret.raw"
    secret.write_bytes(secrets.token_bytes(64 * 1024))
    targets = {
        str(secret): secret.read_bytes(),
        "/etc/passwd": Path("/etc/passwd").read_bytes(),
        f"/proc/{service.api.pid}/environ": KEY_B.encode(),
    }
    stored = leaked = sent = 0
    statuses: dict[int, int] = {}
    with httpx.Client(base_url=service.base_url, headers={"X-API-Key": KEY_A}, timeout=60) as http:
        for target in targets:
            for hostile in hostile_uploads(target):
                r = http.post(
                    "/api/v1/terrains",
                    files={"file": (hostile.filename, hostile.data)},
                    data={"resolution_m": "1"},
                )
                sent += 1
                statuses[r.status_code] = statuses.get(r.status_code, 0) + 1
                stored += r.status_code == 201
                body = r.content
                if KEY_B.encode() in body or any(
                    content[i : i + 24] in body
                    for content in targets.values()
                    for i in range(0, min(len(content), 4096), 512)
                ):
                    leaked += 1
    print(f"hostile uploads sent: {sent}; stored: {stored}; answers with target bytes: {leaked}")
    print(f"  statuses: {dict(sorted(statuses.items()))}")


def _big_csv(path: Path, side: int) -> int:
    rng = np.random.default_rng(1)
    with path.open("w") as out:
        for _ in range(side):
            row = rng.normal(0.0, 1.0, side)
            out.write(",".join(f"{v:.17f}" for v in row) + "\n")
    return path.stat().st_size


def probe_heavy_work(service: Service, workdir: Path) -> None:
    csv = workdir / "big.csv"
    size = _big_csv(csv, 2048)
    pid = service.api.pid
    with httpx.Client(base_url=service.base_url, timeout=600) as http:
        a = {"X-API-Key": KEY_A}
        cpu0, rss0, t0 = _own_cpu_s(pid), _rss_mib(pid), time.perf_counter()
        with csv.open("rb") as stream:
            r = http.post(
                "/api/v1/terrains",
                files={"file": ("big.csv", stream)},
                data={"resolution_m": "1"},
                headers=a,
            )
        wall = time.perf_counter() - t0
        print(
            f"CSV upload {size / 1e6:.0f} MB (2048² cells): {r.status_code} in {wall:.1f} s; "
            f"API process CPU {_own_cpu_s(pid) - cpu0:.2f} s, RSS {rss0:.0f} → "
            f"{_rss_mib(pid):.0f} MiB"
        )
        cpu0, t0 = _own_cpu_s(pid), time.perf_counter()
        r = http.post("/api/v1/terrains/fractal", json={"nodes": 2048}, headers=a)
        print(
            f"fractal nodes 2048: {r.status_code} in {time.perf_counter() - t0:.1f} s; API "
            f"process CPU {_own_cpu_s(pid) - cpu0:.2f} s"
        )
        b = {"X-API-Key": KEY_B}
        latencies: list[float] = []

        def send() -> int:
            with csv.open("rb") as stream:
                return http.post(
                    "/api/v1/terrains",
                    files={"file": ("big.csv", stream)},
                    data={"resolution_m": "1"},
                    headers=a,
                ).status_code

        with concurrent.futures.ThreadPoolExecutor(4) as pool:
            uploads = [pool.submit(send) for _ in range(4)]
            while not all(f.done() for f in uploads):
                t0 = time.perf_counter()
                http.get("/api/v1/presets", headers=b)
                latencies.append(time.perf_counter() - t0)
                time.sleep(0.05)
        codes = [f.result() for f in uploads]
        print(
            f"key B GET /presets during 4 concurrent CSV uploads of key A ({codes}): "
            f"median {statistics.median(latencies) * 1000:.0f} ms, max "
            f"{max(latencies) * 1000:.0f} ms over {len(latencies)} requests"
        )


PROBE_PLAN = {
    "planner": {"max_candidates": 26},
    "uncertainty": {"samples": 500, "seed": 1},
    "simulation": {"dt_s": 1e-4, "max_drive_s": 3600, "speed_m_s": 0.005},
}
LONG_PLAN = {
    "planner": {"max_candidates": 2},
    "uncertainty": {"samples": 20, "seed": 2},
    "simulation": {"dt_s": 1e-4, "max_drive_s": 60},
}


def _pool_cpu_over(worker_pid: int, window_s: float) -> float:
    import psutil

    def sample() -> dict[int, float]:
        return cpu_by_pid(psutil.Process(worker_pid).children(recursive=True))

    before = sample()
    time.sleep(window_s)
    return sum(t - before.get(pid, 0.0) for pid, t in sample().items())


def _wait_status(http: httpx.Client, plan_id: str, wanted: tuple[str, ...], limit_s: float) -> str:
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        status = str(http.get(f"/api/v1/plans/{plan_id}").json()["status"])
        if status in wanted:
            return status
        time.sleep(0.1)
    return "still waiting"


def probe_work(service: Service) -> None:
    a = httpx.Client(base_url=service.base_url, headers={"X-API-Key": KEY_A}, timeout=60)
    b = httpx.Client(base_url=service.base_url, headers={"X-API-Key": KEY_B}, timeout=60)
    with a, b:
        ta = a.post("/api/v1/terrains/fractal", json={"demo": True}).json()["id"]
        tb = b.post("/api/v1/terrains/fractal", json={"demo": True}).json()["id"]
        body = {"start_m": [1, 1], "goal_m": [7, 7]}
        r = a.post("/api/v1/plans", json={"terrain_id": ta, **body, **PROBE_PLAN})
        print(f"the probe's plan: {r.status_code} — {r.json().get('detail', '')[:160]}")
        accepted: list[str] = []
        answer = None
        for _ in range(200):
            cheap = {"planner": {"max_candidates": 1}, "simulation": {"max_drive_s": 600}}
            r = a.post("/api/v1/plans", json={"terrain_id": ta, **body, **cheap})
            if r.status_code != 202:
                answer = r
                break
            accepted.append(r.json()["id"])
        if answer is not None:
            print(
                f"active plans of key A accepted before a refusal: {len(accepted)}; then "
                f"{answer.status_code}, Retry-After {answer.headers.get('retry-after')}"
            )
        for plan_id in accepted:
            a.post(f"/api/v1/plans/{plan_id}/cancel")
        long_plans = [
            a.post("/api/v1/plans", json={"terrain_id": ta, **body, **LONG_PLAN}).json()["id"]
            for _ in range(2)
        ]
        for plan_id in long_plans:
            _wait_status(a, plan_id, ("simulating",), 120)
        submitted = time.monotonic()
        b_plan = b.post("/api/v1/plans", json={"terrain_id": tb, **body}).json()["id"]
        status = _wait_status(b, b_plan, ("planning", "simulating", "succeeded"), 120)
        left_s = time.monotonic() - submitted
        done = _wait_status(b, b_plan, ("succeeded", "failed"), 300)
        still = [a.get(f"/api/v1/plans/{p}").json()["status"] for p in long_plans]
        print(
            f"key B's demo plan left 'queued' ({status}) {left_s:.1f} s after its submit and "
            f"{done} after {time.monotonic() - submitted:.1f} s; key A's long plans: {still}"
        )
        worker_pid = service.workers[0].pid
        busy = _pool_cpu_over(worker_pid, 1.0)
        cancelled = time.monotonic()
        for plan_id in long_plans:
            a.post(f"/api/v1/plans/{plan_id}/cancel")
        quiet_after = None
        while time.monotonic() - cancelled < 30:
            if _pool_cpu_over(worker_pid, 0.25) < 0.05:
                quiet_after = time.monotonic() - cancelled
                break
        print(
            f"pool CPU before DELETE {busy:.2f} CPU-s/s; quiet (< 0.2 CPU-s/s) "
            f"{quiet_after if quiet_after is None else round(quiet_after, 2)} s after DELETE"
        )


def _raw(port: int, head: bytes, *, body: bytes = b"", wait_s: float = 15.0) -> tuple[bytes, float]:
    """Send ``head`` (and ``body``) on a fresh socket; (what came back, seconds to it)."""
    import socket

    started = time.perf_counter()
    with socket.create_connection(("127.0.0.1", port), timeout=wait_s) as sock:
        sock.sendall(head + body)
        try:
            answer = sock.recv(65536)
        except TimeoutError:
            answer = b""
    return answer, time.perf_counter() - started


def _status_line(answer: bytes) -> str:
    return answer.split(b"\r\n", 1)[0].decode(errors="replace") or "connection closed"


def _port(service: Service) -> int:
    return int(service.base_url.rsplit(":", 1)[1])


def probe_refuse_before_reading(service: Service) -> None:
    import socket

    port = _port(service)
    size = 200 * 1024 * 1024
    head = (
        f"POST /api/v1/terrains HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; "
        f"boundary=b\r\nContent-Length: {size}\r\n\r\n"
    ).encode()
    answer, took = _raw(port, head, wait_s=5)
    print(
        f"200 MiB upload without a key, request head only: '{_status_line(answer)}' after "
        f"{took:.3f} s, before a byte of the body was sent"
    )
    sent = 0
    started = time.perf_counter()
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(head)
        sock.setblocking(False)
        chunk = b"x" * (1 << 16)
        answer = b""
        while sent < size and time.perf_counter() - started < 20:
            try:
                answer = sock.recv(65536)
                if answer:
                    break
            except BlockingIOError:
                pass
            try:
                sent += sock.send(chunk)
            except (BlockingIOError, BrokenPipeError, ConnectionResetError):
                time.sleep(0.01)
    print(
        f"same, the body sent as fast as the socket takes it: '{_status_line(answer)}' with "
        f"{sent / 1e6:.1f} MB in the socket buffers ({time.perf_counter() - started:.2f} s)"
    )
    expect = head.replace(b"\r\n\r\n", b"\r\nExpect: 100-continue\r\n\r\n")
    answer, took = _raw(port, expect)
    print(f"same with Expect: 100-continue: '{_status_line(answer)}' ({took:.2f} s)")


def probe_auth_failures(service: Service) -> None:
    with httpx.Client(base_url=service.base_url, timeout=10) as http:
        codes = []
        for i in range(30):
            spoof = {"X-Forwarded-For": f"10.0.{i}.1", "X-API-Key": f"wrong-key-{i:02d}-0123456789"}
            codes.append(http.get("/api/v1/presets", headers=spoof).status_code)
        good = http.get("/api/v1/presets", headers={"X-API-Key": KEY_A})
    first_429 = codes.index(429) + 1 if 429 in codes else None
    print(
        f"30 wrong keys from one address with rotating X-Forwarded-For: 401 × {codes.count(401)},"
        f" first 429 at attempt {first_429}; then a correct key from that address: "
        f"{good.status_code} (Retry-After {good.headers.get('retry-after')})"
    )


def _api_redis_clients(redis_url: str, api_pid: int) -> int:
    import redis

    client = redis.Redis.from_url(redis_url)
    try:
        names = [c.get("name", "") for c in client.client_list()]
    finally:
        client.close()
    return sum(1 for name in names if f":api:{api_pid}" in name)


def probe_streams(service: Service) -> None:
    import threading

    a = httpx.Client(base_url=service.base_url, headers={"X-API-Key": KEY_A}, timeout=60)
    with a:
        terrain = a.post("/api/v1/terrains/fractal", json={"demo": True}).json()["id"]
        plan = a.post(
            "/api/v1/plans",
            json={"terrain_id": terrain, "start_m": [1, 1], "goal_m": [7, 7], **LONG_PLAN},
        ).json()["id"]
        before = _api_redis_clients(service.env["REDIS_URL"], service.api.pid)
        stop = threading.Event()
        statuses: list[int] = []
        opened = threading.Semaphore(0)

        def stream() -> None:
            with httpx.Client(base_url=service.base_url, headers={"X-API-Key": KEY_A}) as c:
                try:
                    with c.stream("GET", f"/api/v1/plans/{plan}/events", timeout=60) as r:
                        statuses.append(r.status_code)
                        opened.release()
                        if r.status_code == 200:
                            stop.wait(30)
                except httpx.HTTPError:
                    statuses.append(0)
                    opened.release()

        threads = [threading.Thread(target=stream, daemon=True) for _ in range(60)]
        for t in threads:
            t.start()
        for _ in threads:
            opened.acquire(timeout=30)
        during = _api_redis_clients(service.env["REDIS_URL"], service.api.pid)
        stop.set()
        for t in threads:
            t.join(timeout=30)
        time.sleep(2.0)
        after = _api_redis_clients(service.env["REDIS_URL"], service.api.pid)
        a.delete(f"/api/v1/plans/{plan}")
    accepted = statuses.count(200)
    print(
        f"60 event streams of key A: {accepted} accepted, {statuses.count(429)} × 429; the API's "
        f"Redis connections {before} before, {during} while open, {after} after they closed"
    )


def probe_rest(service: Service) -> None:
    port = _port(service)
    big = b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * 1_000_000 + b"\r\n\r\n"
    answer, took = _raw(port, big)
    print(f"1 MB header: '{_status_line(answer)}' in {took:.3f} s")
    many = b"GET /healthz HTTP/1.1\r\nHost: x\r\n" + b"X-A: b\r\n" * 20_000 + b"\r\n"
    answer, took = _raw(port, many)
    print(f"20,000 headers: '{_status_line(answer)}' in {took:.3f} s")
    answer, took = _raw(port, b"GET /healthz HTTP/1.1\r\nHost: x\r\n", wait_s=60)
    line = answer.split(b"\r\n", 1)[0].decode() or "connection closed"
    print(f"half a request head, then silence: '{line}' after {took:.1f} s")
    with httpx.Client(base_url=service.base_url, timeout=10) as http:
        docs = http.get("/docs")
        names = ("x-content-type-options", "x-frame-options", "content-security-policy")
        shown = {n: docs.headers.get(n, "-")[:40] for n in names}
        external = [u for u in ("cdn.jsdelivr", "unpkg.com", "fonts.googleapis") if u in docs.text]
        ready = http.get("/readyz").json()
    print(f"/docs headers: {shown}; external asset hosts in the page: {external or 'none'}")
    print(f"/readyz without a key tells: {sorted(ready)}")


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="roverpath-probe-") as directory:
        workdir = Path(directory)
        service = Service(
            workdir,
            extra_env={
                "ROVERPATH_API_KEYS": f"{KEY_A},{KEY_B}",
                "ROVERPATH_MAX_GRID_CELLS": str(2048 * 2048),
            },
        )
        try:
            service.set_workers(1, concurrency=2)
            print("== 1. uploads that try to read server files ==")
            probe_uploads(service, workdir)
            print("== 2. heavy uploads and generated terrains ==")
            probe_heavy_work(service, workdir)
            print("== 3. work per key ==")
            probe_work(service)
            print("== 4. refuse before reading ==")
            probe_refuse_before_reading(service)
            print("== 5. event streams ==")
            probe_streams(service)
            print("== 6. the rest ==")
            probe_rest(service)
            print("== 7. failed keys (last: the address stays blocked for the window) ==")
            probe_auth_failures(service)
        finally:
            service.close()


if __name__ == "__main__":
    main()
