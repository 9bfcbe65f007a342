"""Soil maps beside a terrain: a class raster (upload) or painted regions, each class a preset.

A soil map is stored once and never changed (a plan names the one it used, so a result can be
read again with what produced it); a new map is a new id. The checks are the science core's
(:mod:`roverpath.terrain.soil_map`): the map must have the DEM's grid, every class a legend
entry, every legend entry a known soil preset.
"""

from __future__ import annotations

from typing import IO, Any

from roverpath.errors import InputError
from roverpath.services.errors import ConflictError, NotFoundError
from roverpath.services.terrains import TerrainService, is_empty_upload, unknown_terrain
from roverpath.store.keys import ID_PATTERN
from roverpath.terrain import Terrain
from roverpath.terrain.soil_map import parse_legend, read_soil_map, soil_map_from_regions


class SoilMapService:
    def __init__(self, terrains: TerrainService) -> None:
        self.terrains = terrains
        self.store = terrains.store

    def upload(
        self, terrain_id: str, data: IO[bytes] | bytes, filename: str, legend: str
    ) -> dict[str, Any]:
        """``data``: the file's bytes or a seekable stream (a spooled upload), copied to the
        confined reader in chunks, never held whole. Only the terrain's grid is read (its
        frame: shape, cell size, origin, CRS), none of its elevation tiles."""
        terrain = self._frame(terrain_id)
        if is_empty_upload(data):
            raise InputError(
                "the uploaded soil map is empty; send the class raster in the field 'file'.",
                field="file",
            )
        soil_map = read_soil_map(
            data,
            filename or "soil-map",
            terrain,
            parse_legend(legend),
            read_classes=self.terrains.parser.read_soil_classes,
        )
        return self._save(terrain_id, soil_map, filename or None)

    def from_regions(
        self, terrain_id: str, default_soil: str, regions: list[dict[str, Any]], name: str | None
    ) -> dict[str, Any]:
        terrain = self._frame(terrain_id)
        soil_map = soil_map_from_regions(terrain, default_soil, regions)
        return self._save(terrain_id, soil_map, name)

    def _frame(self, terrain_id: str) -> Terrain:
        """The caller's terrain's grid without its elevations (every cell 0.0: a soil map
        reads only the shape, cell size, origin and CRS); NotFoundError as for the terrain."""
        self.terrains.get(terrain_id)
        terrain = self.store.terrains.frame(terrain_id)
        if terrain is None:
            raise NotFoundError(unknown_terrain(terrain_id))
        return terrain

    def _save(self, terrain_id: str, soil_map: Any, name: str | None) -> dict[str, Any]:
        record = self.store.terrains.save_soil_map(terrain_id, soil_map, name=name)
        if record is None:
            raise NotFoundError(f"the terrain {terrain_id} expired while the map was read.")
        return self.view(record)

    def get(self, terrain_id: str, soil_map_id: str, *, classes: bool = False) -> dict[str, Any]:
        self.terrains.get(terrain_id)
        record = (
            self.store.terrains.get_soil_map_record(terrain_id, soil_map_id)
            if ID_PATTERN.match(soil_map_id)
            else None
        )
        if record is None:
            raise NotFoundError(unknown_soil_map(terrain_id, soil_map_id))
        out = self.view(record)
        if classes:
            soil_map = self.store.terrains.load_soil_map(terrain_id, soil_map_id)
            if soil_map is None:
                raise NotFoundError(unknown_soil_map(terrain_id, soil_map_id))
            out["classes"] = soil_map.classes.tolist()
        return out

    def list_maps(self, terrain_id: str) -> list[dict[str, Any]]:
        self.terrains.get(terrain_id)
        return [self.view(r) for r in self.store.terrains.soil_maps(terrain_id)]

    def delete(self, terrain_id: str, soil_map_id: str) -> None:
        """Delete one soil map of the caller's terrain, freeing its storage; ConflictError
        while a plan not finished uses it. Finished plans that used it keep their results."""
        self.get(terrain_id, soil_map_id)
        active = self.store.terrains.active_plan_using(terrain_id, soil_map_id)
        if active is not None:
            raise ConflictError(
                f"the soil map {soil_map_id} is in use by plan {active}, which has not "
                f"finished; cancel it first (POST /api/v1/plans/{active}/cancel) or wait for "
                "it to finish, then delete the soil map."
            )
        if not self.store.terrains.delete_soil_map(terrain_id, soil_map_id):
            raise NotFoundError(unknown_soil_map(terrain_id, soil_map_id))

    def view(self, record: dict[str, Any]) -> dict[str, Any]:
        base = f"/api/v1/terrains/{record['terrain_id']}/soil-maps/{record['id']}"
        expiry = self.store.terrains.soil_map_expires_at(record["terrain_id"], record["id"])
        return {
            **record,
            "expires_at": expiry,
            "links": {"self": base, "classes": f"{base}?classes=true"},
        }


def unknown_soil_map(terrain_id: str, soil_map_id: str) -> str:
    return (
        f"terrain {terrain_id} has no soil map {soil_map_id!r}: it was never stored, was "
        f"deleted or expired with the terrain; GET /api/v1/terrains/{terrain_id}/soil-maps "
        "lists them."
    )
