"""Logging for the API and the workers.

``configure_logging("api")`` (``roverpath serve``) and ``configure_logging("worker")``
(``roverpath worker``) install one handler on the root logger, on stderr:

* ``ROVERPATH_LOG_FORMAT=text`` (the default): ``2026-12-16T18:00:00.123Z INFO api
  roverpath.api.access [req=… plan=…] GET /api/v1/plans/… 200 3.1 ms``
* ``ROVERPATH_LOG_FORMAT=json``: one JSON object a line with ``ts``, ``level``, ``component``,
  ``logger``, ``message``, ``request_id``, ``plan_id`` (null when none) and, for an exception,
  ``exc``.

``ROVERPATH_LOG_LEVEL`` (default INFO) sets the level. The request and plan id come from
:mod:`roverpath.observability.context`, so every line written while a request or a job is in
hand carries them, whichever library wrote it.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
from typing import Any

from roverpath.observability.context import plan_id_var, request_id_var

LOG_FORMATS = ("text", "json")


class ContextFilter(logging.Filter):
    """Adds ``request_id``, ``plan_id`` and ``component`` to every record."""

    def __init__(self, component: str) -> None:
        super().__init__()
        self.component = component

    def filter(self, record: logging.LogRecord) -> bool:
        record.request_id = request_id_var.get()
        record.plan_id = plan_id_var.get()
        record.component = self.component
        return True


def _utc(created: float) -> str:
    return (
        time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(created))
        + f".{int(created % 1 * 1000):03d}Z"
    )


class TextFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        ids = []
        if request_id := getattr(record, "request_id", None):
            ids.append(f"req={request_id}")
        if plan_id := getattr(record, "plan_id", None):
            ids.append(f"plan={plan_id}")
        where = f" [{' '.join(ids)}]" if ids else ""
        line = (
            f"{_utc(record.created)} {record.levelname} {getattr(record, 'component', '-')} "
            f"{record.name}{where} {record.getMessage()}"
        )
        if record.exc_info:
            line += "\n" + self.formatException(record.exc_info)
        return line


class JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        doc: dict[str, Any] = {
            "ts": _utc(record.created),
            "level": record.levelname,
            "component": getattr(record, "component", None),
            "logger": record.name,
            "message": record.getMessage(),
            "request_id": getattr(record, "request_id", None),
            "plan_id": getattr(record, "plan_id", None),
        }
        if record.exc_info:
            doc["exc"] = self.formatException(record.exc_info)
        return json.dumps(doc, default=str)


def log_format() -> str:
    value = os.environ.get("ROVERPATH_LOG_FORMAT", "text").strip().lower() or "text"
    if value not in LOG_FORMATS:
        raise ValueError(f"ROVERPATH_LOG_FORMAT must be text or json, got {value!r}")
    return value


def configure_logging(component: str, *, stream: Any = None) -> logging.Handler:
    """One stderr handler on the root logger in the configured format (replacing one this
    function installed before); returns it."""
    root = logging.getLogger()
    for handler in list(root.handlers):
        if getattr(handler, "_roverpath", False):
            root.removeHandler(handler)
    handler = logging.StreamHandler(stream or sys.stderr)
    handler._roverpath = True  # type: ignore[attr-defined]
    handler.addFilter(ContextFilter(component))
    handler.setFormatter(JsonFormatter() if log_format() == "json" else TextFormatter())
    root.addHandler(handler)
    level = os.environ.get("ROVERPATH_LOG_LEVEL", "INFO").strip().upper() or "INFO"
    root.setLevel(level if level in logging.getLevelNamesMapping() else "INFO")
    return handler
