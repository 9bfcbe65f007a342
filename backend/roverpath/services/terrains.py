"""Terrains: read an upload or generate a fractal, validate it, store it, read it back.

A service is built per request for one caller (:class:`Access`): what it stores belongs to the
caller, and a terrain of another owner reads as unknown (404). Uploads are read, and fractal
terrains made, by an :class:`UploadParser`: in a confined child process, a bounded number at
once per API process (:mod:`roverpath.isolation`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import IO, Any

from roverpath.errors import InputError
from roverpath.isolation import (
    IsolationLimits,
    Slots,
    SlotsBusyError,
    fractal_isolated,
    read_image_isolated,
    read_soil_classes_isolated,
    read_upload_isolated,
)
from roverpath.services.access import SHARED, Access
from roverpath.services.errors import ConflictError, NotFoundError, UnavailableError
from roverpath.services.idempotency import Idempotency, fingerprint
from roverpath.store import Store, TerrainRecord
from roverpath.store.keys import ID_PATTERN
from roverpath.terrain import Terrain
from roverpath.terrain.decimate import Decimated, decimated, decimation_step
from roverpath.terrain.fractal import DEFAULT_DEMO_SPEC, FractalSpec, Hill
from roverpath.terrain.io import refuse_label_references
from roverpath.terrain.window import ReadWindow


class ParsersBusyError(UnavailableError):
    """Every parse slot of this API process stayed busy for the whole wait."""

    title = "Parsers busy"
    slug = "parsers-busy"

    def __init__(self, busy: SlotsBusyError, retry_after_s: int) -> None:
        super().__init__(
            f"this API process is already reading {busy.slots} upload(s) or generating "
            f"terrains (ROVERPATH_PARSE_CONCURRENCY) and none finished within {busy.waited_s:g} s; "
            f"nothing was stored: send the request again in {retry_after_s} s (Retry-After)."
        )
        self.retry_after_s = retry_after_s


@dataclass
class UploadParser:
    """How this process reads uploads and makes fractal terrains: one confined child each, at
    most ``slots.count`` at once (shared by every request of the process)."""

    limits: IsolationLimits = field(default_factory=IsolationLimits)
    slots: Slots = field(default_factory=lambda: Slots(2, 30.0))

    @classmethod
    def from_settings(cls, settings: Any) -> UploadParser:
        limits = IsolationLimits(
            timeout_s=settings.parse_timeout_s,
            cpu_s=settings.parse_cpu_s,
            memory_bytes=settings.parse_memory_bytes,
            require_landlock=settings.require_sandbox,
        )
        return cls(limits, Slots(settings.parse_concurrency, settings.parse_wait_s))

    @contextmanager
    def _slot(self) -> Iterator[None]:
        try:
            with self.slots.hold():
                yield
        except SlotsBusyError as busy:
            raise ParsersBusyError(busy, retry_after_s=5) from None

    def read(self, upload: IO[bytes] | bytes, filename: str, **options: Any) -> Terrain:
        """An upload (bytes or a stream), by :func:`read_dem_bytes`'s rules and signature. A
        label naming another file is refused here, before any reader starts."""
        refuse_label_references(upload, filename)
        with self._slot():
            return read_upload_isolated(upload, filename, limits=self.limits, **options)

    def read_soil_classes(self, upload: IO[bytes] | bytes, filename: str, grid: Any) -> Any:
        """A soil-class upload checked against a terrain's grid (terrain/soil_map.py
        ``soil_classes``), in a child: its class ids, one byte a cell."""
        refuse_label_references(upload, filename)
        with self._slot():
            return read_soil_classes_isolated(upload, filename, grid, limits=self.limits)

    def read_image(self, upload: IO[bytes] | bytes, filename: str, grid: Any) -> Any:
        """An orthoimage upload onto a terrain's grid (services/images.py), in a child."""
        with self._slot():
            return read_image_isolated(upload, filename, grid, limits=self.limits)

    def fractal(self, spec: FractalSpec, *, max_cells: int) -> Terrain:
        with self._slot():
            return fractal_isolated(spec, max_cells=max_cells, limits=self.limits)


_DEFAULT_PARSER = UploadParser()


def is_empty_upload(data: IO[bytes] | bytes) -> bool:
    """Whether an upload (bytes or a seekable stream, left rewound) has no byte."""
    if isinstance(data, bytes | bytearray | memoryview):
        return not data
    data.seek(0)
    empty = not data.read(1)
    data.seek(0)
    return empty


def stream_digest(upload: IO[bytes]) -> tuple[bytes, int]:
    """SHA-256 and size of a seekable stream, read in chunks; the stream is rewound."""
    digest = hashlib.sha256()
    size = 0
    upload.seek(0)
    while chunk := upload.read(1 << 20):
        digest.update(chunk)
        size += len(chunk)
    upload.seek(0, os.SEEK_SET)
    return digest.digest(), size


class TerrainService:
    def __init__(
        self,
        store: Store,
        *,
        max_grid_cells: int,
        access: Access = SHARED,
        idempotency_ttl_s: int = 24 * 3600,
        parser: UploadParser | None = None,
    ) -> None:
        self.store = store
        self.max_grid_cells = max_grid_cells
        self.access = access
        self.idempotency = Idempotency(store, ttl_s=idempotency_ttl_s)
        self.parser = parser or _DEFAULT_PARSER

    def upload(
        self,
        data: IO[bytes] | bytes,
        filename: str,
        *,
        resolution_m: float | None = None,
        z_scale_m: float | None = None,
        z_offset_m: float = 0.0,
        bbox: tuple[float, float, float, float] | None = None,
        resample_m: float | None = None,
        idempotency_key: str | None = None,
    ) -> tuple[TerrainRecord, bool]:
        """Read and validate the file, then store it; nothing is stored when it is refused.

        ``data`` is the file's bytes or a seekable binary stream (a spooled upload: it is
        hashed and copied in chunks, never held whole). ``bbox`` and ``resample_m`` choose a
        window and a coarser cell size, read in the confined child
        (:mod:`roverpath.terrain.window`). Returns the record and whether it is a repeat of an
        earlier request with the same ``idempotency_key``."""
        window = ReadWindow.of(bbox, resample_m)  # refuse bad numbers before any work
        if isinstance(data, bytes | bytearray | memoryview):
            digest, size = hashlib.sha256(data).digest(), len(data)
        else:
            digest, size = stream_digest(data)

        def create() -> str:
            if size == 0:
                raise InputError(
                    "the uploaded file is empty; send the DEM in the multipart field 'file'.",
                    field="file",
                )
            terrain = self.parser.read(
                data,
                filename or "upload",
                resolution_m=resolution_m,
                z_scale_m=z_scale_m,
                z_offset_m=z_offset_m,
                max_cells=self.max_grid_cells,
                bbox=None if window is None else window.bbox,
                resample_m=None if window is None else window.resample_m,
            )
            return self.store.terrains.save(
                terrain, name=filename or None, owner=self.access.owner
            ).id

        fields: dict[str, object] = {
            "filename": filename,
            "resolution_m": resolution_m,
            "z_scale_m": z_scale_m,
            "z_offset_m": z_offset_m,
        }
        if window is not None:  # only when given, so earlier keys still match their requests
            fields["bbox"] = None if window.bbox is None else list(window.bbox)
            fields["resample_m"] = window.resample_m
        request = fingerprint("terrains", fields, blob_sha256=digest)
        return self._once(idempotency_key, request, create)

    def fractal(
        self, *, demo: bool, overrides: dict[str, Any], idempotency_key: str | None = None
    ) -> tuple[TerrainRecord, bool]:
        """A fractal terrain (the CLI's generator); ``demo`` starts from the default demo."""
        changes = {k: v for k, v in overrides.items() if v is not None}

        def create() -> str:
            base = DEFAULT_DEMO_SPEC if demo else FractalSpec()
            spec_changes = dict(changes)
            if isinstance(spec_changes.get("hill"), dict):
                spec_changes["hill"] = Hill(**spec_changes["hill"])
            spec = dataclasses.replace(base, **spec_changes)
            terrain = self.parser.fractal(spec, max_cells=self.max_grid_cells)
            name = "default demo terrain" if demo and not changes else "fractal terrain"
            return self.store.terrains.save(terrain, name=name, owner=self.access.owner).id

        request = fingerprint("terrains/fractal", {"demo": demo, **changes})
        return self._once(idempotency_key, request, create)

    def _once(
        self, idempotency_key: str | None, request: str, create: Any
    ) -> tuple[TerrainRecord, bool]:
        def exists(terrain_id: str) -> bool:
            return self.store.terrains.get_record(terrain_id) is not None

        terrain_id, replayed = self.idempotency.run(
            self.access, idempotency_key, request, create, exists
        )
        return self.get(terrain_id), replayed

    def get(self, terrain_id: str) -> TerrainRecord:
        """The caller's terrain; NotFoundError when it does not exist or is another's."""
        record = (
            self.store.terrains.get_record(terrain_id) if ID_PATTERN.match(terrain_id) else None
        )
        if record is None or not self.access.can_see(record.owner):
            raise NotFoundError(unknown_terrain(terrain_id))
        return record

    def load(self, terrain_id: str) -> Terrain:
        if self.access.enforced:
            self.get(terrain_id)
        terrain = self.store.terrains.load(terrain_id) if ID_PATTERN.match(terrain_id) else None
        if terrain is None:
            raise NotFoundError(unknown_terrain(terrain_id))
        return terrain

    def elevation_npy(self, terrain_id: str) -> Iterator[bytes]:
        """The caller's terrain's elevations as the pieces of a float64 ``.npy`` file, read
        from its tiles a band at a time (:meth:`~roverpath.store.terrains.TerrainRepository.
        elevation_npy`); NotFoundError when it does not exist or is another's."""
        self.get(terrain_id)
        pieces = self.store.terrains.elevation_npy(terrain_id)
        if pieces is None:
            raise NotFoundError(unknown_terrain(terrain_id))
        return pieces

    def decimated(self, terrain_id: str, max_side: int) -> Decimated:
        """The caller's terrain as block means at most ``max_side`` cells a side
        (:func:`roverpath.terrain.decimate.decimate`), computed from its tiles one row of
        tiles at a time (:meth:`~roverpath.store.terrains.TerrainRepository.block_mean`), so
        the whole grid is never decoded here; NotFoundError when it does not exist, is
        another's, or goes meanwhile."""
        record = self.get(terrain_id).record
        rows, cols = int(record["rows"]), int(record["cols"])
        d = float(record["resolution_m"])
        step = decimation_step(rows, cols, max_side)
        z = self.store.terrains.block_mean(terrain_id, step)
        if z is None:
            raise NotFoundError(unknown_terrain(terrain_id))
        return decimated(z, d, step)

    def delete(self, terrain_id: str) -> None:
        """Delete the caller's terrain and its soil maps, freeing their storage; ConflictError
        while a plan not finished runs on it (cancel that first). Finished plans on it keep
        their results."""
        self.get(terrain_id)
        active = self.store.terrains.active_plan_using(terrain_id)
        if active is not None:
            raise ConflictError(
                f"the terrain {terrain_id} is in use by plan {active}, which has not finished; "
                f"cancel it first (POST /api/v1/plans/{active}/cancel) or wait for it to "
                "finish, then delete the terrain."
            )
        self.store.images.delete_all(terrain_id)  # its orthoimages (services/images.py)
        if not self.store.terrains.delete(terrain_id):
            raise NotFoundError(unknown_terrain(terrain_id))

    def owned(self, limit: int) -> list[TerrainRecord]:
        """The caller's terrains, newest first."""
        return self.store.terrains.owned(self.access.owner, limit)


def unknown_terrain(terrain_id: str) -> str:
    return (
        f"there is no terrain {terrain_id!r}: it was never uploaded, was deleted or expired; "
        "upload it with POST /api/v1/terrains (or make one with POST /api/v1/terrains/fractal) "
        "and use the id in the answer."
    )
