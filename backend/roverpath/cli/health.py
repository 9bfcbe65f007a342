"""``roverpath health api|worker|viewer``: the containers' health checks (exit 0 healthy, 1 not).

- ``api``: ``GET /healthz`` of the API on this machine answers 200.
- ``viewer``: the viewer's page on this machine answers 200.
- ``worker``: a worker on this machine (its name ends in ``@`` and this host name, as
  ``roverpath worker`` names it) has a live heartbeat in the store (``REDIS_URL``): the worker
  beats from its main process every ``ROVERPATH_WORKER_HEARTBEAT_S`` and the beat lapses after
  three periods, so a hung or dead worker turns unhealthy within that.
"""

from __future__ import annotations

import argparse
import socket
import sys
from typing import Any

import httpx


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "health",
        help="health check of a service on this machine (for container health checks)",
        description="Exit 0 when the named service on this machine is healthy, 1 otherwise "
        "(with the reason on stderr).",
    )
    p.add_argument("service", choices=["api", "worker", "viewer"])
    p.add_argument("--port", type=int, help="the service's port (api 8000, viewer 8080)")
    p.add_argument("--timeout-s", type=float, default=3.0, help="give up after (3)")
    p.set_defaults(func=run_health)


def run_health(args: argparse.Namespace) -> int:
    if args.service == "worker":
        return _worker_alive()
    port = args.port or (8000 if args.service == "api" else 8080)
    url = f"http://127.0.0.1:{port}" + ("/healthz" if args.service == "api" else "/")
    try:
        status = httpx.get(url, timeout=args.timeout_s).status_code
    except httpx.HTTPError as exc:
        print(f"roverpath: {args.service} at {url} does not answer ({exc}).", file=sys.stderr)
        return 1
    if status != 200:
        print(f"roverpath: {args.service} at {url} answered {status}.", file=sys.stderr)
        return 1
    return 0


def _worker_alive() -> int:
    import redis

    from roverpath.settings import get_settings
    from roverpath.store.keys import KeyLayout

    settings = get_settings()
    host = socket.gethostname()
    pattern = KeyLayout(settings.key_prefix).worker(f"*@{host}")
    try:
        client = redis.Redis.from_url(
            settings.redis_url, socket_timeout=3, socket_connect_timeout=3
        )
        alive = next(iter(client.scan_iter(match=pattern, count=200)), None) is not None
    except redis.RedisError as exc:
        print(f"roverpath: the store at REDIS_URL does not answer ({exc}).", file=sys.stderr)
        return 1
    if not alive:
        print(f"roverpath: no worker on {host} has a live heartbeat.", file=sys.stderr)
        return 1
    return 0
