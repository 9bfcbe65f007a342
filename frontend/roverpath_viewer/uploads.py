"""The DEM size limit, checked when the browser announces an upload, before any byte is kept.

How viser 1.1.1 uploads a file (its ``UploadButton.tsx`` and ``GuiApi``): the browser sends one
``FileTransferStartUpload`` message carrying the file's name and ``size_bytes``, then the file
in 512 KiB ``FileTransferPart`` messages, one after the other, without waiting for any answer.
The server keeps a transfer only if its start handler registered it: parts of an unknown
transfer are dropped on arrival. The server answers each part with a ``FileTransferPartAck``;
the browser keeps the upload button disabled and its "Uploading" notification spinning until
an acknowledgement says every byte arrived. ``on_upload`` fires only once the whole file is
buffered on the server.

So :class:`UploadGate` sits in front of viser's start handler, on this tab's connection. A
file within the limit goes on to viser unchanged. A file over it is never registered, so its
parts are dropped as they arrive (read off the socket and discarded, never buffered, never
passed to ``on_upload``, never sent to the API). The gate then answers the browser with one
acknowledgement of the whole size (the button comes back), hides viser's "Uploading"
notification for that transfer, and calls ``on_refused`` (the page's own notification).

viser has no message that makes the browser stop sending: its upload loop ignores the server.
The bytes of a refused file still cross the socket once; they are not kept.

This uses viser's private message classes and handler registry, which is why viser is pinned
to 1.1.1 in pyproject.toml. If they are missing, :meth:`UploadGate.install` returns ``False``
and the page falls back to checking the size once the file has arrived (before the API call).
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import viser

log = logging.getLogger(__name__)

# the API's own default (ROVERPATH_MAX_UPLOAD_BYTES), used until the API has said its limit
DEFAULT_MAX_UPLOAD_BYTES = 1024 * 2**20
# viser 1.1.1's client names its progress notification "upload-" + the transfer's uuid
_VISER_NOTIFICATION_PREFIX = "upload-"


def human_bytes(n: float) -> str:
    """``n`` bytes as a person reads them: 512 B, 25.3 KiB, 1.2 MiB, 3 GiB."""
    for unit in ("B", "KiB", "MiB"):
        if n < 1024:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} GiB"


@dataclass(frozen=True)
class UploadLimit:
    """The largest DEM this page accepts and where that number comes from."""

    max_bytes: int
    source: str  # "the API's limit", "this viewer's --max-upload-mb", ...

    def describe(self) -> str:
        return f"{human_bytes(self.max_bytes)} ({self.source})"


class UploadLimits:
    """The limit the page applies: the API's (``GET /api/v1/limits``), lowered by the viewer's
    ``--max-upload-mb`` when that is smaller. Shared by every tab; thread-safe."""

    def __init__(self, viewer_max_bytes: int | None = None) -> None:
        self.viewer_max_bytes = viewer_max_bytes
        self._api_max_bytes: int | None = None
        self._lock = threading.Lock()

    def set_api_limit(self, max_bytes: int) -> None:
        with self._lock:
            self._api_max_bytes = int(max_bytes)

    def current(self) -> UploadLimit:
        with self._lock:
            api = self._api_max_bytes
        viewer = self.viewer_max_bytes
        if api is not None and (viewer is None or api <= viewer):
            return UploadLimit(api, "the API's limit")
        if viewer is not None:
            return UploadLimit(viewer, "this viewer's --max-upload-mb")
        return UploadLimit(DEFAULT_MAX_UPLOAD_BYTES, "the API's default; it did not say its own")


def refusal(name: str, size_bytes: int, limit: UploadLimit) -> str | None:
    """The sentence refusing ``name`` of ``size_bytes``, or ``None`` when it may be sent."""
    if size_bytes <= limit.max_bytes:
        return None
    return (
        f"{name} is {human_bytes(size_bytes)}; the limit is {limit.describe()}. Nothing was "
        "sent to the API: crop or downsample the DEM (or save it as a compressed GeoTIFF), "
        "or raise ROVERPATH_MAX_UPLOAD_BYTES on the API."
    )


class UploadGate:
    """Refuses this tab's over-limit uploads at their start message (module docstring)."""

    def __init__(
        self,
        client: viser.ClientHandle,
        limit: Callable[[], UploadLimit],
        on_refused: Callable[[str, int, UploadLimit], None],
    ) -> None:
        self.client = client
        self.limit = limit
        self.on_refused = on_refused
        self.refused = 0  # transfers refused so far (their parts are dropped by viser)

    def install(self) -> bool:
        """Put the gate in front of viser's start handler; ``False`` where viser differs.

        Called before the tab's upload button exists, so no transfer can start ungated.
        """
        try:
            from viser import _messages as messages

            gui: Any = self.client.gui
            interface: Any = gui._websock_interface
            viser_start = gui._handle_file_transfer_start
            interface.unregister_handler(messages.FileTransferStartUpload, viser_start)
        except (ImportError, AttributeError, AssertionError, ValueError) as exc:
            log.warning("viser's upload internals differ (%s); sizes are checked on arrival", exc)
            return False
        self._messages = messages
        self._interface = interface
        self._viser_start = viser_start
        interface.register_handler(messages.FileTransferStartUpload, self._on_start)
        return True

    def _on_start(self, client_id: Any, message: Any) -> None:
        """On the event loop, in message order: before any part of this transfer is handled."""
        limit = self.limit()
        size = int(message.size_bytes)
        if refusal(message.filename, size, limit) is None:
            self._viser_start(client_id, message)
            return
        self.refused += 1
        with contextlib.suppress(Exception):  # the tab may have gone meanwhile
            # first hide viser's "Uploading" notification (the browser showed it before it sent
            # this message), then say "every byte arrived": the browser re-enables the button,
            # and its update of the now hidden notification changes nothing
            self._interface.queue_message(
                self._messages.RemoveNotificationMessage(
                    _VISER_NOTIFICATION_PREFIX + message.transfer_uuid
                )
            )
            self._interface.queue_message(
                self._messages.FileTransferPartAck(
                    source_component_uuid=message.source_component_uuid,
                    transfer_uuid=message.transfer_uuid,
                    transferred_bytes=size,
                    total_bytes=size,
                )
            )
        self.on_refused(str(message.filename), size, limit)
