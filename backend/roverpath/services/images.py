"""Orthoimages beside a terrain: upload one GeoTIFF, list them, read one resampled.

An upload is read in the confined child of :mod:`roverpath.isolation` (as DEMs and soil maps
are) by :func:`roverpath.terrain.orthoimage.read_orthoimage_at`, which resamples it onto the
terrain's grid (reprojecting it when its CRS is another one) and refuses what cannot be placed
on the terrain. The stored image has one RGBA pixel per terrain cell
(:mod:`roverpath.store.images`); a read gives it as PNG or ``.npy``, on the terrain's grid or,
with ``max_side``, on the same coarser grid as ``GET …/elevation?max_side=`` (block means,
:mod:`roverpath.terrain.decimate`), so a client can lay it on the elevations it read.
"""

from __future__ import annotations

import io
from typing import IO, Any

import numpy as np
import rasterio
from numpy.typing import NDArray
from rasterio.io import MemoryFile

from roverpath.errors import InputError
from roverpath.services.errors import NotFoundError
from roverpath.services.terrains import TerrainService, is_empty_upload
from roverpath.store.keys import ID_PATTERN
from roverpath.terrain.decimate import decimation_step
from roverpath.terrain.orthoimage import ImageGrid, fit_rgba


class ImageService:
    def __init__(self, terrains: TerrainService) -> None:
        self.terrains = terrains
        self.store = terrains.store

    def upload(self, terrain_id: str, data: IO[bytes] | bytes, filename: str) -> dict[str, Any]:
        """``data``: the file's bytes or a stream (read in chunks by the child's feeder). Only
        the terrain's grid is read (shape, cell size, origin, CRS), none of its elevation
        tiles: the image is resampled to the grid, never compared with the heights."""
        self.terrains.get(terrain_id)
        terrain = self.store.terrains.frame(terrain_id)
        if terrain is None:
            raise NotFoundError(f"the terrain {terrain_id} expired while the image was read.")
        if is_empty_upload(data):
            raise InputError(
                "the uploaded orthoimage is empty; send the GeoTIFF in the field 'file'.",
                field="file",
            )
        grid = ImageGrid(
            terrain.rows, terrain.cols, terrain.resolution_m, terrain.origin_m, terrain.crs_wkt
        )
        image = self.terrains.parser.read_image(data, filename or "image.tif", grid)
        record = {
            "name": filename or None,
            "rows": terrain.rows,
            "cols": terrain.cols,
            "coverage": round(image.coverage, 6),
            "source": image.metadata,
        }
        stored = self.store.images.save(terrain_id, image.rgba, record)
        if stored is None:
            raise NotFoundError(f"the terrain {terrain_id} expired while the image was read.")
        return self.view(stored)

    def list_images(self, terrain_id: str) -> list[dict[str, Any]]:
        self.terrains.get(terrain_id)
        return [self.view(r) for r in self.store.images.records(terrain_id)]

    def get(self, terrain_id: str, image_id: str) -> dict[str, Any]:
        self.terrains.get(terrain_id)
        record = (
            self.store.images.get_record(terrain_id, image_id)
            if ID_PATTERN.match(image_id)
            else None
        )
        if record is None:
            raise NotFoundError(unknown_image(terrain_id, image_id))
        return self.view(record)

    def pixels(
        self, terrain_id: str, image_id: str, max_side: int | None
    ) -> tuple[NDArray[np.uint8], int]:
        """The (rows, cols, 4) RGBA pixels, at most ``max_side`` a side, and the step used."""
        record = self.get(terrain_id, image_id)
        rgba = self.store.images.load(terrain_id, image_id)
        if rgba is None:
            raise NotFoundError(unknown_image(terrain_id, image_id))
        step = decimation_step(int(record["rows"]), int(record["cols"]), max_side)
        return fit_rgba(rgba, step), step

    def view(self, record: dict[str, Any]) -> dict[str, Any]:
        base = f"/api/v1/terrains/{record['terrain_id']}/images/{record['id']}"
        key = self.store.keys.image(record["terrain_id"], record["id"])
        return {
            **record,
            "expires_at": self.store.context.expiries([key])[0],
            "links": {"self": base, "png": f"{base}/pixels", "npy": f"{base}/pixels?format=npy"},
        }


def png_bytes(rgba: NDArray[np.uint8]) -> bytes:
    """An RGBA PNG of (rows, cols, 4) pixels, row 0 at the top (north)."""
    rows, cols = rgba.shape[:2]
    with rasterio.Env(GDAL_PAM_ENABLED="NO"), MemoryFile() as memory:
        with memory.open(driver="PNG", width=cols, height=rows, count=4, dtype="uint8") as png:
            png.write(np.ascontiguousarray(rgba.transpose(2, 0, 1)))
        return bytes(memory.read())


def npy_bytes(rgba: NDArray[np.uint8]) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(rgba), allow_pickle=False)
    return buffer.getvalue()


def unknown_image(terrain_id: str, image_id: str) -> str:
    return (
        f"terrain {terrain_id} has no orthoimage {image_id!r}: it was never stored or it "
        f"expired with the terrain; GET /api/v1/terrains/{terrain_id}/images lists them."
    )
