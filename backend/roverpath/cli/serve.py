"""``roverpath serve``: the HTTP API (uvicorn), settings from the environment."""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "serve",
        help="start the HTTP API",
        description="Start the HTTP API on HOST:PORT. Reads REDIS_URL and the ROVERPATH_* "
        "settings from the environment (docs/operations.md), including the limits on slow "
        "and abusive clients (ROVERPATH_MAX_HEADER_BYTES, ROVERPATH_HEADER_TIMEOUT_S, "
        "ROVERPATH_KEEPALIVE_TIMEOUT_S, ROVERPATH_MAX_CONNECTIONS).",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to bind (127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, help="port (8000)")
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        help="API processes on the one port (1); with more than one, /metrics sums their "
        "request series (prometheus_client's multiprocess mode, in a temporary directory)",
    )
    p.add_argument("--log-level", default="info", help="uvicorn log level (info)")
    p.set_defaults(func=run_serve)


def run_serve(args: argparse.Namespace) -> int:
    import os
    import shutil
    import tempfile

    import uvicorn

    from roverpath.api.server import uvicorn_options
    from roverpath.observability.metrics import MULTIPROC_ENV
    from roverpath.settings import get_settings

    # refuse bad settings here, with their message, before uvicorn starts
    settings = get_settings()
    metrics_dir = None
    if args.workers > 1 and not os.environ.get(MULTIPROC_ENV):
        # the processes are started after this and inherit it; a fresh directory, so no
        # series of an earlier run are summed in
        metrics_dir = tempfile.mkdtemp(prefix="roverpath-metrics-")
        os.environ[MULTIPROC_ENV] = metrics_dir
    try:
        uvicorn.run(
            "roverpath.api.app:create_app",
            factory=True,
            host=args.host,
            port=args.port,
            workers=args.workers,
            log_level=args.log_level,
            # httptools with head size and time limits, keep-alive and concurrency limits, and
            # no forwarded headers believed by uvicorn (ROVERPATH_TRUSTED_PROXIES does that)
            **uvicorn_options(settings),
        )
    finally:
        if metrics_dir is not None:
            shutil.rmtree(metrics_dir, ignore_errors=True)
    return 0
