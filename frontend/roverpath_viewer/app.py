"""The viser server: one :class:`~roverpath_viewer.session.Session` per browser tab.

The viewer is a client of the HTTP API only (docs/viewer.md): it never reads Redis or runs
science code; every number it shows comes from ``/api/v1`` through
:class:`roverpath.client.RoverpathClient`, which sends the viewer's API key (``--api-key``) on every
call, uploads and event streams included. The websocket accepts only the viewer's own page and
the ``--allow-origin`` origins (:mod:`roverpath_viewer.origin_guard`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence

import viser

from roverpath_viewer.api_calls import DEFAULT_TIMEOUT_S, ApiRunner
from roverpath_viewer.origin_guard import allowed_origins, origin_checked_serve
from roverpath_viewer.plan_links import plan_of_client
from roverpath_viewer.session import Session
from roverpath_viewer.state import SharedState
from roverpath_viewer.uploads import UploadLimits

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080
DEFAULT_API_URL = "http://127.0.0.1:8000"


class ViewerApp:
    def __init__(
        self,
        *,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        api_url: str = DEFAULT_API_URL,
        max_upload_bytes: int | None = None,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        api_key: str | None = None,
        allow_origins: Sequence[str] = (),
        open_newest: bool = True,
    ) -> None:
        # the page's DEM limit: the API's own (GET /limits), lowered by max_upload_bytes
        self.shared = SharedState(
            ApiRunner(api_url, timeout_s=timeout_s, api_key=api_key),
            UploadLimits(max_upload_bytes),
            open_newest=open_newest,
        )
        # the websocket takes only the viewer's own page and --allow-origin (origin_guard.py)
        server: list[viser.ViserServer] = []
        self.origin_check = allowed_origins(
            host, lambda: server[0].get_port() if server else port, allow_origins
        )
        with origin_checked_serve(self.origin_check):
            self.server = viser.ViserServer(host=host, port=port, label="roverpath", verbose=False)
        server.append(self.server)
        self.url = f"http://{host}:{self.server.get_port()}"
        self.sessions: dict[int, Session] = {}
        self._lock = threading.Lock()
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    def _connect(self, client: viser.ClientHandle) -> None:
        session = Session(client, self.shared, plan_of_client(self.server, client.client_id))
        with self._lock:
            self.sessions[client.client_id] = session

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            session = self.sessions.pop(client.client_id, None)
        if session is not None:
            session.close()

    def serve_forever(self) -> None:
        try:
            while True:
                time.sleep(3600)
        finally:
            self.stop()

    def stop(self) -> None:
        with self._lock:
            sessions = list(self.sessions.values())
        for session in sessions:
            session.close()
        self.server.stop()
        self.shared.runner.close()
