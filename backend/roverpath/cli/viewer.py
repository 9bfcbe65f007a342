"""``roverpath viewer``: the viser 3-D page (package ``roverpath_viewer`` under frontend/)."""

from __future__ import annotations

import argparse
import os
from typing import Any

from roverpath.errors import InputError


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "viewer",
        help="start the viser 3-D page",
        description="Start the browser viewer on HOST:PORT, a client of the HTTP API at URL "
        "(docs/viewer.md).",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to bind (127.0.0.1)")
    p.add_argument("--port", type=int, default=8080, help="port (8080)")
    p.add_argument(
        "--api",
        default=os.environ.get("ROVERPATH_API_URL", "http://127.0.0.1:8000"),
        help="base URL of the API ($ROVERPATH_API_URL, else http://127.0.0.1:8000)",
    )
    p.add_argument(
        "--max-upload-mb",
        type=float,
        default=None,
        help="largest DEM the page accepts, MiB, when lower than the API's own limit "
        "(by default the API's, read from GET /api/v1/limits)",
    )
    p.add_argument(
        "--api-key",
        default=os.environ.get("ROVERPATH_VIEWER_API_KEY") or None,
        help="API key sent (X-API-Key) on every API call, when the API has keys "
        "($ROVERPATH_VIEWER_API_KEY; prefer the variable: arguments show in process lists)",
    )
    p.add_argument(
        "--allow-origin",
        action="append",
        default=[],
        metavar="ORIGIN",
        help="another origin (scheme://host[:port]) whose pages may open the viewer's websocket, "
        "e.g. the address of a reverse proxy in front of it; repeatable (the viewer's own "
        "http://host:port origins are always allowed)",
    )
    p.add_argument(
        "--no-open-newest",
        action="store_true",
        help="open a new page empty instead of on the caller's newest plan",
    )
    p.add_argument(
        "--api-timeout-s",
        type=float,
        default=20.0,
        help="how long one API request may take before the page says so (20)",
    )
    p.set_defaults(func=run_viewer)


def run_viewer(args: argparse.Namespace) -> int:
    if not 0 < args.port < 65536:
        raise InputError(f"--port must lie between 1 and 65535, got {args.port}.", field="port")
    if not args.api_timeout_s > 0:
        raise InputError(
            f"--api-timeout-s must be positive, got {args.api_timeout_s}.", field="api_timeout_s"
        )
    if args.max_upload_mb is not None and not args.max_upload_mb > 0:
        raise InputError(
            f"--max-upload-mb must be positive, got {args.max_upload_mb}.", field="max_upload_mb"
        )
    if not args.api.startswith(("http://", "https://")):
        raise InputError(f"--api must be an http(s) URL, got {args.api!r}.", field="api")
    if args.api_key is not None and not args.api_key.strip():
        raise InputError("--api-key must not be empty.", field="api_key")
    try:
        from roverpath_viewer.app import ViewerApp
        from roverpath_viewer.origin_guard import normalise_origin
    except ImportError as exc:
        raise InputError(
            f"the viewer is not installed ({exc}); run `make install` (it installs viser)."
        ) from exc
    origins = []
    for origin in args.allow_origin:
        try:
            origins.append(normalise_origin(origin))
        except ValueError as exc:
            raise InputError(f"--allow-origin: {exc}.", field="allow_origin") from None
    app = ViewerApp(
        host=args.host,
        port=args.port,
        api_url=args.api,
        max_upload_bytes=None if args.max_upload_mb is None else int(args.max_upload_mb * 2**20),
        timeout_s=args.api_timeout_s,
        api_key=args.api_key,
        allow_origins=origins,
        open_newest=not args.no_open_newest,
    )
    key_note = ", with an API key" if args.api_key else ""
    print(f"roverpath viewer at {app.url}  (API {args.api}{key_note})", flush=True)
    app.serve_forever()
    return 0
