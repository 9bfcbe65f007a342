"""Parse untrusted files, and make costly terrains, in a confined child process.

The API reads every uploaded DEM and soil-class raster, and generates every fractal terrain, in
a fresh ``python -m roverpath.isolation.child`` process (:mod:`roverpath.isolation.child`):

- **No secrets to find.** The child starts with an environment of a few harmless variables (no
  API keys, no Redis URL) and, where the kernel has Landlock, can read nothing but its own
  directory and the installed Python and GDAL/PROJ files: not ``/proc``, not ``/etc``, not the
  parent's environment. It writes no file, starts no program and reaches no network.
- **Bounded cost.** Address space, CPU seconds and wall time are capped (:class:`IsolationLimits`),
  and a process-wide :class:`Slots` caps how many children run at once, so a burst of uploads
  queues here instead of taking every core of the API host; the API's event loop never parses.
- **Untrusted answer.** The child's answer is one frame of JSON plus raw float64
  (:mod:`roverpath.isolation.protocol`), read with bounds and rebuilt by
  :func:`~roverpath.terrain.model.make_terrain`, which validates it again. The elevations
  are read from the pipe into one buffer that becomes the terrain's array: a big grid is held
  once in this process, not twice.

The readers themselves also refuse labels that name other files and datasets whose file list
is more than the upload (:mod:`roverpath.terrain.labels`, :mod:`roverpath.terrain.io`); the
child is the layer that holds even if GDAL is talked into opening something anyway.

The science core knows nothing of this package: the child calls the same ``read_dem_bytes_at``
and ``fractal_terrain`` the CLI calls in-process.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import subprocess
import sys
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from roverpath.errors import InputError, PlacementError, TerrainFormatError, TerrainTooLargeError
from roverpath.isolation.protocol import ProtocolError, read_frame_from
from roverpath.terrain.fractal import FractalSpec
from roverpath.terrain.model import Terrain, make_terrain

__all__ = [
    "IsolationError",
    "IsolationLimits",
    "ReadLimitError",
    "Slots",
    "SlotsBusyError",
    "fractal_isolated",
    "read_image_isolated",
    "read_soil_classes_isolated",
    "read_upload_isolated",
]

log = logging.getLogger(__name__)

MiB = 1024 * 1024
_MAX_HEADER_BYTES = 4 * MiB
_STDERR_KEEP_BYTES = 16 * 1024
_COPY_CHUNK_BYTES = 1 * MiB

# What the child inherits of the environment: nothing a secret could hide in. PYTHONPATH
# lets a development checkout's child import the same code as its parent.
_PASSED_VARIABLES = (
    "PATH",
    "PYTHONPATH",
    "GDAL_DATA",
    "PROJ_DATA",
    "PROJ_LIB",
    "OPENBLAS_CORETYPE",
    "OPENBLAS_L2_SIZE",
)

_INPUT_ERRORS: dict[str, type[InputError]] = {
    cls.__name__: cls
    for cls in (InputError, TerrainFormatError, TerrainTooLargeError, PlacementError)
}


@dataclass(frozen=True)
class IsolationLimits:
    """What one child may use. ``require_landlock``: refuse to parse where the kernel cannot
    confine the child (the label checks and file-list checks still hold without it)."""

    timeout_s: float = 120.0
    cpu_s: int = 120
    memory_bytes: int = 4096 * MiB
    require_landlock: bool = False


class IsolationError(RuntimeError):
    """The child could not be run, or broke the protocol (a server-side failure, 500)."""


class ReadLimitError(InputError):
    """The child ran past a limit of :class:`IsolationLimits` on this file (422)."""


class SlotsBusyError(Exception):
    """Every parse slot stayed busy for the whole wait (the API answers 503 + Retry-After)."""

    def __init__(self, slots: int, waited_s: float) -> None:
        super().__init__(f"all {slots} parse slots busy for {waited_s:g} s")
        self.slots = slots
        self.waited_s = waited_s


class Slots:
    """At most ``count`` children at once in this process; :meth:`hold` waits ``wait_s``."""

    def __init__(self, count: int, wait_s: float) -> None:
        self.count = count
        self.wait_s = wait_s
        self._semaphore = threading.BoundedSemaphore(count)

    @contextmanager
    def hold(self) -> Iterator[None]:
        if not self._semaphore.acquire(timeout=self.wait_s):
            raise SlotsBusyError(self.count, self.wait_s)
        try:
            yield
        finally:
            self._semaphore.release()


def read_upload_isolated(
    upload: IO[bytes] | bytes,
    filename: str,
    *,
    resolution_m: float | None = None,
    z_scale_m: float | None = None,
    z_offset_m: float = 0.0,
    max_cells: int,
    limits: IsolationLimits | None = None,
    bbox: tuple[float, float, float, float] | None = None,
    resample_m: float | None = None,
) -> Terrain:
    """Read an uploaded DEM (or soil-class raster) in a confined child.

    ``upload`` is the file's bytes or a binary stream (copied in chunks, never held whole).
    Same rules and errors as :func:`roverpath.terrain.io.read_dem_bytes`, plus
    :class:`ReadLimitError` when the child runs past ``limits``. ``bbox`` and ``resample_m``
    go to the child, which reads only that window (:mod:`roverpath.terrain.window`).
    """
    from roverpath.terrain.io import upload_file_name

    with tempfile.TemporaryDirectory(prefix="roverpath-upload-") as directory:
        work_dir = Path(directory)
        stored = work_dir / upload_file_name(filename)
        _copy_upload(upload, stored)
        request = {
            "op": "read_dem",
            "path": str(stored),
            "filename": filename,
            "options": {
                "resolution_m": resolution_m,
                "z_scale_m": z_scale_m,
                "z_offset_m": z_offset_m,
                "max_cells": max_cells,
                "bbox": None if bbox is None else [float(v) for v in bbox],
                "resample_m": None if resample_m is None else float(resample_m),
            },
        }
        return _run_child(request, work_dir, limits or IsolationLimits(), max_cells, filename)


def read_image_isolated(
    upload: IO[bytes] | bytes, filename: str, grid: Any, *, limits: IsolationLimits | None = None
) -> Any:
    """Read an uploaded orthoimage onto ``grid`` (a
    :class:`roverpath.terrain.orthoimage.ImageGrid`) in a confined child: an
    :class:`~roverpath.terrain.orthoimage.Orthoimage`. ``upload``: bytes or a binary stream
    (copied in chunks, never held whole). Same rules and errors as
    :func:`roverpath.terrain.orthoimage.read_orthoimage_at`, plus :class:`ReadLimitError`."""
    return _read_onto_grid("read_image", upload, filename, grid, limits, _image_from_answer)


def read_soil_classes_isolated(
    upload: IO[bytes] | bytes, filename: str, grid: Any, *, limits: IsolationLimits | None = None
) -> NDArray[np.uint8]:
    """An uploaded soil-class raster read and checked against ``grid`` (a
    :class:`roverpath.terrain.orthoimage.ImageGrid`: the terrain's) in a confined child, by
    :func:`roverpath.terrain.soil_map.soil_classes`: its class ids, one byte a cell.
    ``upload``: bytes or a binary stream (copied in chunks, never held whole). Same rules
    and errors, plus :class:`ReadLimitError`."""
    classes: NDArray[np.uint8] = _read_onto_grid(
        "read_soil_classes", upload, filename, grid, limits, _classes_from_answer
    )
    return classes


def _read_onto_grid(
    op: str,
    upload: IO[bytes] | bytes,
    filename: str,
    grid: Any,
    limits: IsolationLimits | None,
    decode: Any,
) -> Any:
    """Run ``op`` on an upload read onto a terrain's ``grid`` in a child; ``decode`` reads
    its answer (a grid's cells at most)."""
    from roverpath.terrain.io import upload_file_name

    cells = int(grid.rows) * int(grid.cols)
    with tempfile.TemporaryDirectory(prefix=f"roverpath-{op}-") as directory:
        work_dir = Path(directory)
        stored = work_dir / upload_file_name(filename)
        _copy_upload(upload, stored)
        request = {
            "op": op,
            "path": str(stored),
            "filename": filename,
            "grid": dataclasses.asdict(grid),
        }
        return _run_child(request, work_dir, limits or IsolationLimits(), cells, filename, decode)


def _copy_upload(upload: IO[bytes] | bytes, stored: Path) -> None:
    """The upload into the child's directory, a stream in 1 MiB pieces."""
    with stored.open("wb") as out:
        if isinstance(upload, bytes | bytearray | memoryview):
            out.write(upload)
        else:
            while chunk := upload.read(_COPY_CHUNK_BYTES):
                out.write(chunk)


def _classes_from_answer(
    answer: _Answer, returncode: int, limits: IsolationLimits, max_cells: int, name: str
) -> NDArray[np.uint8]:
    """The child's class ids: (rows, cols) uint8 of exactly the grid's ``max_cells``."""
    header, payload = _checked_answer(answer, returncode, limits, max_cells, name)
    try:
        rows, cols = int(header["rows"]), int(header["cols"])
        if rows * cols != max_cells or rows * cols != len(payload):
            raise ValueError(f"{rows}×{cols} does not match {len(payload)} bytes")
    except (KeyError, TypeError, ValueError) as error:
        raise IsolationError(f"the isolated reader's answer is inconsistent: {error}") from None
    return np.frombuffer(payload, dtype=np.uint8).reshape(rows, cols)


def _image_from_answer(
    answer: _Answer, returncode: int, limits: IsolationLimits, max_cells: int, name: str
) -> Any:
    """The child's orthoimage: (rows, cols, 4) uint8 of exactly the grid's ``max_cells``."""
    from roverpath.terrain.orthoimage import Orthoimage

    header, payload = _checked_answer(answer, returncode, limits, max_cells, name)
    try:
        rows, cols = int(header["rows"]), int(header["cols"])
        if rows * cols != max_cells or 4 * rows * cols != len(payload):
            raise ValueError(f"{rows}×{cols} does not match {len(payload)} bytes")
        rgba = np.frombuffer(payload, dtype=np.uint8).reshape(rows, cols, 4).copy()
        metadata = header.get("metadata") or {}
        if not isinstance(metadata, dict):
            raise ValueError("metadata is not an object")
    except (KeyError, TypeError, ValueError) as error:
        raise IsolationError(f"the isolated reader's answer is inconsistent: {error}") from None
    return Orthoimage(rgba, metadata)


def fractal_isolated(
    spec: FractalSpec, *, max_cells: int, limits: IsolationLimits | None = None
) -> Terrain:
    """:func:`roverpath.terrain.fractal.fractal_terrain` in a confined child."""
    with tempfile.TemporaryDirectory(prefix="roverpath-fractal-") as directory:
        request = {"op": "fractal", "spec": dataclasses.asdict(spec), "max_cells": max_cells}
        return _run_child(
            request, Path(directory), limits or IsolationLimits(), max_cells, "fractal terrain"
        )


def _child_environment(work_dir: Path) -> dict[str, str]:
    env = {name: os.environ[name] for name in _PASSED_VARIABLES if name in os.environ}
    env.update(
        {
            "HOME": str(work_dir),
            "TMPDIR": str(work_dir),
            "LANG": "C.UTF-8",
            "PYTHONNOUSERSITE": "1",
            "PYTHONDONTWRITEBYTECODE": "1",
            "OMP_NUM_THREADS": "1",
            "OPENBLAS_NUM_THREADS": "1",
            "NUMBA_DISABLE_JIT": "1",
        }
    )
    return env


def _drain(stream: IO[bytes], keep: bytearray, limit: int) -> None:
    """Read ``stream`` to its end, keeping at most ``limit`` bytes (more marks it overlong)."""
    while chunk := stream.read(_COPY_CHUNK_BYTES):
        room = limit + 1 - len(keep)
        if room > 0:
            keep += chunk[:room]


@dataclass
class _Answer:
    """What the child's stdout held: a frame, nothing, or a frame that broke the protocol."""

    frame: tuple[dict[str, Any], bytearray] | None = None
    error: ProtocolError | None = None


def _receive(stream: IO[bytes], answer: _Answer, max_cells: int) -> None:
    """Read the child's one frame (bounded), then drain whatever else it writes."""
    try:
        answer.frame = read_frame_from(
            stream, max_header_bytes=_MAX_HEADER_BYTES, max_payload_bytes=8 * max_cells
        )
    except ProtocolError as error:
        answer.error = error
    _drain(stream, bytearray(), 0)


def _run_child(
    request: dict[str, Any],
    work_dir: Path,
    limits: IsolationLimits,
    max_cells: int,
    name: str,
    decode: Any = None,
) -> Any:
    request = {
        **request,
        "work_dir": str(work_dir),
        "limits": {
            "memory_bytes": limits.memory_bytes,
            "cpu_s": limits.cpu_s,
            "require_landlock": limits.require_landlock,
        },
    }
    try:
        process = subprocess.Popen(
            [sys.executable, "-s", "-m", "roverpath.isolation.child"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            cwd=work_dir,
            env=_child_environment(work_dir),
            close_fds=True,
            start_new_session=True,
        )
    except OSError as error:
        raise IsolationError(f"cannot start the isolated reader: {error}") from error
    assert process.stdin is not None and process.stdout is not None and process.stderr is not None
    answer = _Answer()
    errors = bytearray()
    readers = [
        threading.Thread(target=_receive, args=(process.stdout, answer, max_cells), daemon=True),
        threading.Thread(
            target=_drain, args=(process.stderr, errors, _STDERR_KEEP_BYTES), daemon=True
        ),
    ]
    for reader in readers:
        reader.start()
    try:
        process.stdin.write(json.dumps(request).encode())
        process.stdin.close()
    except BrokenPipeError:
        pass
    try:
        process.wait(timeout=limits.timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        raise ReadLimitError(
            f"reading {name!r} took longer than {limits.timeout_s:g} s "
            "(ROVERPATH_PARSE_TIMEOUT_S), so it was stopped; crop or downsample the file.",
            field="file",
        ) from None
    finally:
        for reader in readers:
            reader.join(timeout=5)
    if errors:
        log.debug("isolated reader stderr for %s: %s", name, bytes(errors[-2000:]))
    return (decode or _terrain_from_answer)(answer, process.returncode, limits, max_cells, name)


def _checked_answer(
    answer: _Answer, returncode: int, limits: IsolationLimits, max_cells: int, name: str
) -> tuple[dict[str, Any], bytearray]:
    """The child's header and payload once it answered ``ok``; its refusal raised."""
    if returncode != 0 or (answer.frame is None and answer.error is None):
        if returncode in (-9, -24):  # SIGKILL or SIGXCPU: the CPU limit
            raise ReadLimitError(
                f"reading {name!r} used more than {limits.cpu_s} s of CPU "
                "(ROVERPATH_PARSE_CPU_S), so it was stopped; crop or downsample the file.",
                field="file",
            )
        raise TerrainFormatError(
            f"this file is not a DEM roverpath can read: the reader stopped on {name!r} "
            f"(exit status {returncode}), so it is corrupt or not what its name says.",
            field="file",
        )
    if answer.error is not None or answer.frame is None:
        raise IsolationError(f"the isolated reader's answer is malformed: {answer.error}")
    header, payload = answer.frame
    if not header.get("ok"):
        kind = str(header.get("error"))
        message = str(header.get("message", ""))
        if kind in _INPUT_ERRORS:
            raise _INPUT_ERRORS[kind](message, field=header.get("field"))
        if kind == "MemoryError":
            raise ReadLimitError(
                f"reading {name!r} needs more than {limits.memory_bytes // MiB} MiB of memory "
                "(ROVERPATH_PARSE_MEMORY_BYTES); crop or downsample the file.",
                field="file",
            )
        raise IsolationError(f"the isolated reader failed: {kind}: {message}")
    return header, payload


def _terrain_from_answer(
    answer: _Answer, returncode: int, limits: IsolationLimits, max_cells: int, name: str
) -> Terrain:
    header, payload = _checked_answer(answer, returncode, limits, max_cells, name)
    try:
        rows, cols = int(header["rows"]), int(header["cols"])
        if rows < 0 or cols < 0 or rows * cols > max_cells or 8 * rows * cols != len(payload):
            raise ValueError(f"{rows}×{cols} does not match {len(payload)} bytes")
        # the pipe's buffer becomes the terrain's array (writable: frombuffer of a bytearray)
        elevation_m = np.frombuffer(payload, dtype="<f8").reshape(rows, cols)
        origin = header.get("origin_m") or [0.0, 0.0]
        metadata = header.get("metadata") or {}
        if not isinstance(metadata, dict):
            raise ValueError("metadata is not an object")
        terrain = make_terrain(
            elevation_m,
            header.get("resolution_m"),
            str(header["source_format"]),
            origin_m=(float(origin[0]), float(origin[1])),
            crs_wkt=header.get("crs_wkt"),
            metadata=metadata,
            max_cells=max_cells,
            copy=False,
        )
    except (KeyError, TypeError, ValueError, IndexError) as error:
        raise IsolationError(f"the isolated reader's answer is inconsistent: {error}") from None
    if not header.get("confined"):
        log.warning(
            "isolated reader ran without Landlock (kernel support missing): %s was read with "
            "the label and file-list checks only",
            name,
        )
    return terrain
