"""The child process of :mod:`roverpath.isolation`: read one request, do it, answer, exit.

Run as ``python -s -m roverpath.isolation.child`` with the request (JSON) on stdin and the
answer on stdout (the frame layout is in :mod:`roverpath.isolation.protocol`). Before it
touches the input it loads everything it will need (numpy, rasterio with GDAL and PROJ, the
readers), then confines itself: resource limits, no core dumps, and Landlock
(:mod:`roverpath.isolation.landlock`) so that it can read only the request's own directory and
the installed Python and GDAL/PROJ data, write nothing, start nothing and reach no network.
Whatever a hostile file makes GDAL attempt, the files of the server stay out of reach.

Operations: ``read_dem`` (an uploaded DEM, by :func:`read_dem_bytes`'s rules),
``read_soil_classes`` (an uploaded soil-class raster checked against a terrain's grid,
:func:`roverpath.terrain.soil_map.soil_classes`, answered one byte a cell), ``read_image``
(an orthoimage onto a terrain's grid, :func:`roverpath.terrain.orthoimage.read_orthoimage_at`)
and ``fractal`` (:func:`roverpath.terrain.fractal.fractal_terrain`).
"""

from __future__ import annotations

import json
import os
import resource
import sys
import sysconfig
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np


def _prepare() -> None:
    """Load now what would otherwise be loaded lazily from files the sandbox will hide."""
    import rasterio
    from rasterio.crs import CRS
    from rasterio.io import MemoryFile

    import roverpath.terrain.fractal
    import roverpath.terrain.io
    import roverpath.terrain.orthoimage  # noqa: F401

    with rasterio.Env(GDAL_PAM_ENABLED="NO"):
        CRS.from_epsg(4326).to_wkt()  # opens PROJ's database
        with (
            MemoryFile() as memory,
            memory.open(driver="GTiff", width=3, height=3, count=1, dtype="float32") as dataset,
        ):
            dataset.write(np.zeros((1, 3, 3), dtype=np.float32))
    "".encode("idna")  # encodings are imported on first use


def _readable_roots(work_dir: Path) -> list[str]:
    """Directories the child may still read: its own work directory, Python's installation
    (standard library, site-packages with GDAL's and PROJ's data) and system GDAL/PROJ data."""
    roots = {str(work_dir)}
    for name in ("stdlib", "platstdlib", "purelib", "platlib"):
        roots.add(sysconfig.get_paths()[name])
    for module in ("rasterio", "numpy", "roverpath"):
        loaded = sys.modules.get(module)
        if loaded is not None and getattr(loaded, "__file__", None):
            roots.add(str(Path(loaded.__file__).resolve().parent.parent))  # type: ignore[arg-type]
    for variable in ("GDAL_DATA", "PROJ_DATA", "PROJ_LIB"):
        if os.environ.get(variable):
            roots.add(os.environ[variable])
    roots.update({"/usr/share/gdal", "/usr/share/proj"})
    return sorted(roots)


def _confine(work_dir: Path, limits: dict[str, Any]) -> bool:
    from roverpath.isolation.landlock import restrict_to

    memory = int(limits["memory_bytes"])
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    cpu = int(limits["cpu_s"])
    resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 1))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    resource.setrlimit(resource.RLIMIT_FSIZE, (0, 0))  # writes no file
    confined = restrict_to(_readable_roots(work_dir))
    if not confined and limits.get("require_landlock"):
        raise OSError("Landlock is not available on this kernel, and the settings require it")
    return confined


def _answer_terrain(out: BinaryIO, terrain: Any, confined: bool) -> None:
    from roverpath.isolation.protocol import write_frame

    z = np.ascontiguousarray(terrain.elevation_m, dtype="<f8")
    header = {
        "ok": True,
        "rows": int(z.shape[0]),
        "cols": int(z.shape[1]),
        "resolution_m": terrain.resolution_m,
        "source_format": terrain.source_format,
        "origin_m": list(terrain.origin_m),
        "crs_wkt": terrain.crs_wkt,
        "metadata": terrain.metadata,
        "confined": confined,
    }
    write_frame(out, header, memoryview(z.data).cast("B"))  # the array itself, not a copy


def _answer_image(out: BinaryIO, image: Any, confined: bool) -> None:
    from roverpath.isolation.protocol import write_frame

    rgba = np.ascontiguousarray(image.rgba, dtype=np.uint8)
    header = {
        "ok": True,
        "rows": int(rgba.shape[0]),
        "cols": int(rgba.shape[1]),
        "metadata": image.metadata,
        "confined": confined,
    }
    write_frame(out, header, rgba.tobytes())


def _answer_classes(out: BinaryIO, classes: Any, confined: bool) -> None:
    from roverpath.isolation.protocol import write_frame

    grid = np.ascontiguousarray(classes, dtype=np.uint8)
    header = {"ok": True, "rows": int(grid.shape[0]), "cols": int(grid.shape[1])}
    write_frame(out, {**header, "confined": confined}, memoryview(grid.data).cast("B"))


def _run(request: dict[str, Any], confined: bool) -> Any:
    from roverpath.terrain.fractal import FractalSpec, Hill, fractal_terrain
    from roverpath.terrain.io import read_dem_bytes_at

    op = request["op"]
    if op == "read_image":
        from roverpath.terrain.orthoimage import ImageGrid, read_orthoimage_at

        grid = dict(request["grid"])
        grid["origin_m"] = tuple(grid["origin_m"])
        return read_orthoimage_at(Path(request["path"]), request["filename"], ImageGrid(**grid))
    if op == "read_soil_classes":
        from roverpath.terrain.orthoimage import ImageGrid
        from roverpath.terrain.soil_map import soil_classes

        grid = dict(request["grid"])
        grid["origin_m"] = tuple(grid["origin_m"])
        path, name = Path(request["path"]), request["filename"]
        return soil_classes(
            lambda options: read_dem_bytes_at(path, name, **options), name, ImageGrid(**grid)
        )
    if op == "read_dem":
        return read_dem_bytes_at(Path(request["path"]), request["filename"], **request["options"])
    if op == "fractal":
        spec_fields = dict(request["spec"])
        if isinstance(spec_fields.get("hill"), dict):
            spec_fields["hill"] = Hill(**spec_fields["hill"])
        return fractal_terrain(FractalSpec(**spec_fields), max_cells=int(request["max_cells"]))
    raise ValueError(f"unknown operation {op!r}")


def main() -> int:
    from roverpath.errors import InputError
    from roverpath.isolation.protocol import write_frame

    out = sys.stdout.buffer
    request = json.loads(sys.stdin.buffer.read())
    _prepare()
    try:
        confined = _confine(Path(request["work_dir"]), request["limits"])
    except OSError as error:
        write_frame(out, {"ok": False, "error": "SandboxError", "message": str(error)})
        return 0
    try:
        terrain = _run(request, confined)
    except InputError as error:
        header = {
            "ok": False,
            "error": type(error).__name__,
            "message": str(error),
            "field": error.field,
        }
        write_frame(out, header)
        return 0
    except MemoryError:
        write_frame(out, {"ok": False, "error": "MemoryError", "message": "out of memory"})
        return 0
    if request["op"] == "read_image":
        _answer_image(out, terrain, confined)
    elif request["op"] == "read_soil_classes":
        _answer_classes(out, terrain, confined)
    else:
        _answer_terrain(out, terrain, confined)
    return 0


if __name__ == "__main__":
    sys.exit(main())
