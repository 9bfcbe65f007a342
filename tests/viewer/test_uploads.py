"""The DEM size limit of the page: which limit applies, the refusal sentence, and the gate on
viser's upload messages, driven over a real viser websocket (no browser: the messages are the
ones viser 1.1.1's client sends, built from viser's own message classes)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import msgspec
import pytest
import viser
from roverpath_viewer.app import ViewerApp
from roverpath_viewer.session import Session
from roverpath_viewer.uploads import (
    DEFAULT_MAX_UPLOAD_BYTES,
    UploadLimit,
    UploadLimits,
    human_bytes,
    refusal,
)
from viewer_helpers import poll
from viser import _messages as messages
from websockets.sync.client import ClientConnection, connect

from roverpath.devstack import free_port
from roverpath.settings import Settings

KiB = 1024


def test_human_bytes() -> None:
    assert human_bytes(512) == "512 B"
    assert human_bytes(16 * KiB) == "16 KiB"
    assert human_bytes(25_300) == "24.7 KiB"
    assert human_bytes(256 * 2**20) == "256 MiB"
    assert human_bytes(3 * 2**30) == "3 GiB"


def test_the_fallback_limit_is_the_apis_own_default() -> None:
    assert Settings.model_fields["max_upload_bytes"].default == DEFAULT_MAX_UPLOAD_BYTES


def test_the_api_limit_applies_unless_the_viewer_asks_for_less() -> None:
    limits = UploadLimits()
    assert limits.current() == UploadLimit(
        DEFAULT_MAX_UPLOAD_BYTES, "the API's default; it did not say its own"
    )
    limits.set_api_limit(16 * KiB)
    assert limits.current() == UploadLimit(16 * KiB, "the API's limit")
    capped = UploadLimits(viewer_max_bytes=10 * KiB)
    assert capped.current().source == "this viewer's --max-upload-mb"  # API not read yet
    capped.set_api_limit(16 * KiB)
    assert capped.current() == UploadLimit(10 * KiB, "this viewer's --max-upload-mb")
    capped.set_api_limit(8 * KiB)
    assert capped.current() == UploadLimit(8 * KiB, "the API's limit")


def test_the_refusal_names_the_file_its_size_and_the_limit() -> None:
    limit = UploadLimit(16 * KiB, "the API's limit")
    assert refusal("a.tif", 16 * KiB, limit) is None  # the limit itself is allowed
    sentence = refusal("a.tif", 16 * KiB + 1, limit)
    assert sentence is not None
    assert sentence.startswith("a.tif is 16 KiB; the limit is 16 KiB (the API's limit).")
    assert "Nothing was sent to the API" in sentence
    assert "ROVERPATH_MAX_UPLOAD_BYTES" in sentence


def _send(ws: ClientConnection, message: messages.Message) -> None:
    ws.send(msgspec.msgpack.encode(message.as_serializable_dict()))


@contextlib.contextmanager
def _viewer_tab(max_upload_bytes: int) -> Iterator[tuple[Session, ClientConnection]]:
    """An in-process viewer (its API is a port where nothing listens, so the page keeps its
    own limit) and one tab of it, connected as viser's browser client connects."""
    port = free_port()
    app = ViewerApp(
        port=port,
        api_url=f"http://127.0.0.1:{free_port()}",
        max_upload_bytes=max_upload_bytes,
        timeout_s=2.0,
    )
    try:
        with connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
            max_size=None,
        ) as ws:
            # viser counts a tab as connected once its first camera message arrives
            _send(
                ws,
                messages.ViewerCameraMessage(
                    wxyz=(1.0, 0.0, 0.0, 0.0),
                    position=(0.0, 0.0, 5.0),
                    fov=1.0,
                    near=0.01,
                    far=100.0,
                    image_height=600,
                    image_width=800,
                    look_at=(0.0, 0.0, 0.0),
                    up_direction=(0.0, 0.0, 1.0),
                ),
            )
            sessions = poll(lambda: list(app.sessions.values()), bool, 30, "the tab's session")
            yield sessions[0], ws
    finally:
        app.stop()


def test_an_over_limit_transfer_is_refused_at_its_start_and_its_parts_are_never_kept() -> None:
    limit = 10 * KiB
    with _viewer_tab(limit) as (session, ws):
        assert session.gated_uploads
        arrived: list[str] = []
        session.upload.on_upload(lambda event: arrived.append(event.target.value.name))
        told: list[str] = []
        notify = session.notify

        def recording_notify(title: str, body: str, **kwargs: Any) -> None:
            told.append(f"{title}: {body}")
            notify(title, body, **kwargs)

        session.notify = recording_notify  # type: ignore[method-assign]
        button: str = session.upload._impl.uuid
        states = session.client.gui._current_file_upload_states
        # 24 KiB announced in three parts, of which only two are sent: were it kept, the
        # transfer would be waiting in viser's buffers with 16 KiB in them
        _send(
            ws,
            messages.FileTransferStartUpload(
                button, "big", "big.asc", "text/plain", part_count=3, size_bytes=24 * KiB
            ),
        )
        for i in range(2):
            _send(ws, messages.FileTransferPart(button, "big", i, b"1" * (8 * KiB)))
        # then a file within the limit; messages are handled in order, so once it has
        # arrived, the parts before it have been handled (dropped) too
        _send(
            ws,
            messages.FileTransferStartUpload(
                button, "small", "small.asc", "text/plain", part_count=1, size_bytes=100
            ),
        )
        _send(ws, messages.FileTransferPart(button, "small", 0, b"2" * 100))
        poll(lambda: list(arrived), bool, 30, "the small file")
        assert arrived == ["small.asc"]  # the big one never reached on_upload
        assert "big" not in states and states == {}  # nor viser's buffers
        assert session.upload_gate.refused == 1
        refused = [t for t in told if t.startswith("Upload refused")]
        assert refused == [
            f"Upload refused: {refusal('big.asc', 24 * KiB, session.shared.limits.current())}"
        ]
        assert "the limit is 10 KiB (this viewer's --max-upload-mb)" in refused[0]


@pytest.mark.parametrize("size", [0, 10 * KiB])
def test_files_within_the_limit_go_through_unchanged(size: int) -> None:
    with _viewer_tab(10 * KiB) as (session, ws):
        arrived: list[int] = []
        session.upload.on_upload(lambda event: arrived.append(len(event.target.value.content)))
        button: str = session.upload._impl.uuid
        parts = [b"3" * size] if size else []
        _send(
            ws,
            messages.FileTransferStartUpload(
                button, "t", "ok.asc", "text/plain", part_count=len(parts), size_bytes=size
            ),
        )
        for i, part in enumerate(parts):
            _send(ws, messages.FileTransferPart(button, "t", i, part))
        poll(lambda: list(arrived), bool, 30, "the file")
        assert arrived == [size]
        assert session.upload_gate.refused == 0
