"""``roverpath plans list | show | wait | cancel | delete | export``: the caller's plans on the
HTTP API.

Beside ``roverpath submit`` (which queues a plan), for the scripts and people that follow plans
afterwards. Every sub-command talks to ``--api`` with ``--api-key`` (ROVERPATH_API_URL,
ROVERPATH_API_KEY). Exit codes as ``submit``'s: 0 done, 2 refused (the API's sentence), 1 the
API failed or could not be reached; ``wait`` and ``show`` of a finished plan exit as the plan
ended (:func:`roverpath.cli.submit.exit_status`: 3 when no path exists).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from roverpath.cli.common import add_api_options, table, write_json
from roverpath.cli.submit import ProgressBar, exit_status, format_result, with_api
from roverpath.client import TERMINAL, ApiError, PlanRecord, RoverpathClient
from roverpath.errors import InputError
from roverpath.exports import waypoints_csv


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "plans",
        help="list, show, wait for, cancel, delete or export plans on the HTTP API",
        description="The caller's plans on the service: list them, show or wait for one, "
        "cancel or delete one, or export a finished one's files.",
    )
    verbs = p.add_subparsers(dest="verb", required=True, metavar="VERB")

    ls = _verb(verbs, "list", "the caller's plans, newest first", _list, plan_id=False)
    ls.add_argument("--limit", type=int, default=20, help="at most this many (20)")
    ls.add_argument("--json", action="store_true", help="print the list as JSON")

    _verb(verbs, "show", "one plan: its status, candidates and recommendation", _show, out=True)
    wait = _verb(verbs, "wait", "follow a plan until it finishes", _wait, out=True)
    wait.add_argument("--timeout-s", type=float, default=600.0, help="give up after (600)")
    _verb(verbs, "cancel", "cancel a queued or running plan (it is kept)", _cancel)
    _verb(
        verbs,
        "delete",
        "delete a finished plan with its results, trajectories and operator paths, freeing "
        "their storage (a plan still queued or running is cancelled instead; delete it again "
        "once it has stopped)",
        _delete,
    )
    export = _verb(
        verbs,
        "export",
        "write a finished plan's files to a directory: plan.json, and per candidate and "
        "operator path trajectory-L.csv and waypoints-L.csv (as `roverpath plan --export` "
        "names them), and paths.geojson for a georeferenced terrain",
        _export,
    )
    export.add_argument("--out", required=True, help="directory to write into (made if absent)")


def _verb(
    verbs: Any,
    name: str,
    what: str,
    command: Callable[[RoverpathClient, argparse.Namespace], int],
    *,
    plan_id: bool = True,
    out: bool = False,
) -> argparse.ArgumentParser:
    """One ``plans`` verb with the API options, the plan id and (``out``) ``--json/--out``."""
    p: argparse.ArgumentParser = verbs.add_parser(name, help=what, description=what + ".")
    add_api_options(p)
    if plan_id:
        p.add_argument("plan_id", help="the plan's id")
    if out:
        p.add_argument("--json", action="store_true", help="print the plan as JSON")
        p.add_argument("--out", help="write the plan as JSON to this file")
    p.set_defaults(func=lambda args: with_api(args, command))
    return p


def _when(epoch_s: float) -> str:
    return datetime.fromtimestamp(epoch_s, UTC).strftime("%Y-%m-%d %H:%M:%SZ")


def _list(api: RoverpathClient, args: argparse.Namespace) -> int:
    if not 1 <= args.limit <= 200:
        raise InputError(f"--limit must be from 1 to 200, got {args.limit}.")
    items = api.list_plans(limit=args.limit)
    if args.json:
        print(json.dumps(items, indent=2))
        return 0
    if not items:
        print("no plans yet: queue one with `roverpath submit`.")
        return 0
    rows = [
        [
            item["id"],
            item["status"],
            _when(item["created_at"]),
            item["terrain_id"],
            item.get("recommended") or "—",
        ]
        for item in items
    ]
    print(table(["plan", "status", "created (UTC)", "terrain", "recommended"], rows))
    return 0


def _show(api: RoverpathClient, args: argparse.Namespace) -> int:
    plan = api.get_plan(args.plan_id)
    write_json(plan, args.out, to_stdout=args.json)
    if not args.json:
        print(format_result(plan) if plan["result"] is not None else _progress_line(plan))
    return exit_status(plan) if plan["status"] in TERMINAL else 0


def _progress_line(plan: PlanRecord) -> str:
    progress = plan["progress"]
    return (
        f"plan {plan['id']}: {plan['status']}, {progress['stage']} "
        f"{100 * float(progress['fraction']):.0f}% — {progress['message']}"
    )


def _wait(api: RoverpathClient, args: argparse.Namespace) -> int:
    bar = ProgressBar(sys.stderr)
    done = api.wait(args.plan_id, timeout_s=args.timeout_s, on_progress=bar.update)
    bar.finish()
    write_json(done, args.out, to_stdout=args.json)
    if not args.json:
        print(format_result(done))
    return exit_status(done)


def _cancel(api: RoverpathClient, args: argparse.Namespace) -> int:
    plan = api.cancel_plan(args.plan_id)
    print(f"plan {plan['id']}: {plan['status']}")
    return 0


def _delete(api: RoverpathClient, args: argparse.Namespace) -> int:
    plan = api.delete_plan(args.plan_id)
    if plan is None:
        print(f"plan {args.plan_id}: deleted")
    else:
        print(
            f"plan {plan['id']}: {plan['status']} (it was still active, so it was cancelled; "
            f"run `roverpath plans delete {plan['id']}` again to remove it)"
        )
    return 0


def _export(api: RoverpathClient, args: argparse.Namespace) -> int:
    plan = api.get_plan(args.plan_id)
    if plan["status"] not in TERMINAL or plan["result"] is None:
        raise InputError(
            f"plan {plan['id']} is {plan['status']}; its files come with its result: "
            f"`roverpath plans wait {plan['id']}` first."
        )
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot make the directory {args.out}: {exc.strerror}.") from None
    written = [_write(out / "plan.json", json.dumps(plan, indent=2, allow_nan=False) + "\n")]
    result = plan["result"]
    labels = [c["label"] for c in result.get("candidates", [])]
    labels += [p["label"] for p in result.get("operator_paths", [])]
    for label in labels:
        for what in ("trajectory", "waypoints"):
            try:
                content = _csv(api, plan["id"], label, what)
            except ApiError as exc:  # e.g. a candidate whose simulation did not run
                print(f"roverpath: {label} {what}: {exc}", file=sys.stderr)
                continue
            written.append(_write(out / f"{what}-{label}.csv", content))
    if (result.get("terrain") or {}).get("crs"):
        written.append(_write(out / "paths.geojson", api.paths_geojson_bytes(plan["id"])))
    for path in written:
        print(f"wrote {path}", file=sys.stderr)
    return 0


def _csv(api: RoverpathClient, plan_id: str, label: str, what: str) -> bytes:
    if label.startswith("op-") and what == "waypoints":  # served as JSON only
        return waypoints_csv(api.waypoints(plan_id, label)).encode()
    return api.export_csv(plan_id, label, what)


def _write(path: Path, content: str | bytes) -> Path:
    try:
        if isinstance(content, str):
            path.write_text(content)
        else:
            path.write_bytes(content)
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror}.") from None
    return path
