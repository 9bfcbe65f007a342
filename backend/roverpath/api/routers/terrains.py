"""/api/v1/terrains: upload a DEM, make a fractal one, read a terrain and its elevations.

The routes are plain ``def``: reading a DEM is CPU work, and FastAPI runs ``def`` routes in its
thread pool, never on the event loop.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, File, Form, Query, Response, UploadFile
from fastapi.responses import StreamingResponse

from roverpath.api.deps import IdempotencyKey, SoilMapServiceDep, TerrainServiceDep
from roverpath.api.schemas import (
    Elevation,
    FractalRequest,
    Problem,
    SoilMapRecord,
    SoilRegionsRequest,
    Terrain,
    TerrainList,
)
from roverpath.terrain.io import SUPPORTED_FORMATS_TEXT
from roverpath.terrain.window import parse_bbox

router = APIRouter(prefix="/terrains", tags=["terrains"])

_PROBLEM = {"model": Problem, "content": {"application/problem+json": {}}}
MAX_LIST = 500
ListLimit = Annotated[
    int, Query(ge=1, le=MAX_LIST, description=f"how many, newest first (1–{MAX_LIST})")
]
IDEMPOTENCY_TEXT = (
    " With an `Idempotency-Key` header, a repeat of the same request (same key, same body) "
    "answers the first answer again (same id, `Idempotent-Replayed: true`) and stores nothing "
    "new; the same key with another body is a 422."
)


def _created(response: Response, terrain_id: str, replayed: bool) -> None:
    response.headers["Location"] = f"/api/v1/terrains/{terrain_id}"
    if replayed:
        response.headers["Idempotent-Replayed"] = "true"


@router.get(
    "",
    response_model=TerrainList,
    summary="The caller's terrains",
    description="The terrains this API key made (all terrains when the service runs without "
    "keys), newest first; expired ones drop out.",
)
def list_terrains(service: TerrainServiceDep, limit: ListLimit = 50) -> dict[str, Any]:
    items = [record.to_dict() for record in service.owned(limit)]
    return {"items": items, "count": len(items), "limit": limit}


@router.post(
    "",
    status_code=201,
    response_model=Terrain,
    summary="Upload a DEM",
    description=f"Multipart upload (field `file`). Formats: {SUPPORTED_FORMATS_TEXT}. The "
    "format is recognised by content, then extension. Cell size comes from georeferencing "
    "where present; give `resolution_m` otherwise (and `z_scale_m` for PNG height maps). "
    "To read part of a big raster give `bbox` = `xmin,ymin,xmax,ymax` (four numbers, comma "
    "separated, in the map coordinates of the DEM's CRS, or in its DEM frame, metres from the "
    "centre of the lower-left cell, for a DEM without one): the cells whose centres lie in it. "
    "`resample_m` averages to a coarser cell size on read (nodata cells left out of each "
    "mean). Only that window is read; the record's `source` says which window and cell size "
    "the terrain came from. A bbox outside the raster, an empty or inverted one, fewer than "
    "3×3 cells, or `resample_m` finer than the file's cells: 422, nothing stored."
    + IDEMPOTENCY_TEXT,
    responses={
        413: {**_PROBLEM, "description": "body over the upload limit, or grid over max cells"},
        429: {**_PROBLEM, "description": "over the storage quota (or the rate limit)"},
        415: {**_PROBLEM, "description": "not a DEM roverpath can read (wrong or corrupt)"},
        422: {**_PROBLEM, "description": "a grid roverpath cannot plan on, or a bad field"},
        409: {
            **_PROBLEM,
            "description": "the first request with this Idempotency-Key is still being handled",
        },
    },
)
def upload_terrain(
    service: TerrainServiceDep,
    response: Response,
    file: Annotated[UploadFile, File(description="the DEM file")],
    resolution_m: Annotated[
        float | None, Form(gt=0, le=1e6, allow_inf_nan=False, description="cell size in metres")
    ] = None,
    z_scale_m: Annotated[
        float | None,
        Form(allow_inf_nan=False, description="metres per stored unit (PNG)"),
    ] = None,
    z_offset_m: Annotated[
        float, Form(allow_inf_nan=False, description="metres added after scaling")
    ] = 0.0,
    bbox: Annotated[
        str | None,
        Form(
            max_length=400,
            description="`xmin,ymin,xmax,ymax`: read only the cells whose centres lie in it "
            "(map coordinates of the DEM's CRS; DEM frame without one), e.g. "
            "`500010,4000020,500040,4000060`",
        ),
    ] = None,
    resample_m: Annotated[
        float | None,
        Form(
            gt=0,
            allow_inf_nan=False,
            description="a coarser cell size in metres, averaged on read (nodata respected)",
        ),
    ] = None,
    idempotency_key: IdempotencyKey = None,
) -> dict[str, Any]:
    record, replayed = service.upload(
        file.file,
        file.filename or "",
        resolution_m=resolution_m,
        z_scale_m=z_scale_m,
        z_offset_m=z_offset_m,
        bbox=None if bbox is None else parse_bbox(bbox),
        resample_m=resample_m,
        idempotency_key=idempotency_key,
    )
    _created(response, record.id, replayed)
    return record.to_dict()


@router.post(
    "/fractal",
    status_code=201,
    response_model=Terrain,
    summary="Make a fractal terrain",
    description="The generator of `roverpath terrain fractal`." + IDEMPOTENCY_TEXT,
    responses={409: _PROBLEM, 413: _PROBLEM, 422: _PROBLEM, 429: _PROBLEM},
)
def fractal_terrain(
    service: TerrainServiceDep,
    response: Response,
    body: FractalRequest,
    idempotency_key: IdempotencyKey = None,
) -> dict[str, Any]:
    overrides = body.model_dump(exclude={"demo"}, exclude_none=True)
    record, replayed = service.fractal(
        demo=body.demo, overrides=overrides, idempotency_key=idempotency_key
    )
    _created(response, record.id, replayed)
    return record.to_dict()


@router.get(
    "/{terrain_id}", response_model=Terrain, summary="A terrain record", responses={404: _PROBLEM}
)
def get_terrain(service: TerrainServiceDep, terrain_id: str) -> dict[str, Any]:
    return service.get(terrain_id).to_dict()


@router.delete(
    "/{terrain_id}",
    status_code=204,
    summary="Delete a terrain",
    description="Deletes the terrain and its soil maps and frees their storage "
    "(GET /api/v1/usage). Plans made on it keep their results; one still running fails as "
    "terrain-gone.",
    responses={404: _PROBLEM},
)
def delete_terrain(service: TerrainServiceDep, terrain_id: str) -> Response:
    service.delete(terrain_id)
    return Response(status_code=204)


@router.get(
    "/{terrain_id}/elevation",
    response_model=Elevation,
    summary="The elevation grid",
    description="JSON rows (row 0 the northern edge, null = nodata), or with `format=npy` "
    "the float64 array as a `.npy` file (NaN = nodata).",
    responses={404: _PROBLEM, 200: {"content": {"application/x-npy": {}}}},
)
def get_elevation(
    service: TerrainServiceDep,
    terrain_id: str,
    format: Annotated[Literal["json", "npy"], Query(description="json or npy")] = "json",
) -> Any:
    if format == "npy":  # streamed from the stored tiles, one band of rows at a time
        return StreamingResponse(
            service.elevation_npy(terrain_id),
            media_type="application/x-npy",
            headers={"Content-Disposition": f'attachment; filename="{terrain_id}.npy"'},
        )
    record = service.get(terrain_id)
    terrain = service.load(terrain_id)
    z = terrain.elevation_m
    rows = np.where(np.isfinite(z), np.round(z, 6), np.nan).tolist()
    grid = [[None if v != v else v for v in row] for row in rows]  # NaN → null
    return {
        "id": terrain_id,
        "rows": terrain.rows,
        "cols": terrain.cols,
        "resolution_m": terrain.resolution_m,
        "origin_m": list(terrain.origin_m),
        "z_min_m": record.record["z_min_m"],
        "z_max_m": record.record["z_max_m"],
        "elevation_m": grid,
    }


@router.post(
    "/{terrain_id}/soil-maps",
    status_code=201,
    response_model=SoilMapRecord,
    summary="Upload a soil-class map beside the DEM",
    description="Multipart `file`: an integer class raster with the DEM's grid (.npy, GeoTIFF, "
    "CSV grid or 8-bit PNG, row 0 north), and `legend`: class id = soil preset pairs, e.g. "
    "`0=lete-sand,1=lunar-regolith-simulant`. Name its id as `soil_map_id` in a plan.",
    responses={404: _PROBLEM, 413: _PROBLEM, 415: _PROBLEM, 422: _PROBLEM, 429: _PROBLEM},
)
def upload_soil_map(
    service: SoilMapServiceDep,
    response: Response,
    terrain_id: str,
    file: Annotated[UploadFile, File(description="the class raster")],
    legend: Annotated[str, Form(max_length=4000, description="'0=preset,1=preset'")],
) -> dict[str, Any]:
    record = service.upload(terrain_id, file.file.read(), file.filename or "", legend)
    response.headers["Location"] = record["links"]["self"]
    return record


@router.post(
    "/{terrain_id}/soil-maps/regions",
    status_code=201,
    response_model=SoilMapRecord,
    summary="Paint a soil map from polygons",
    responses={404: _PROBLEM, 413: _PROBLEM, 422: _PROBLEM, 429: _PROBLEM},
)
def paint_soil_map(
    service: SoilMapServiceDep, response: Response, terrain_id: str, body: SoilRegionsRequest
) -> dict[str, Any]:
    regions = [{"polygon_m": [list(p) for p in r.polygon_m], "soil": r.soil} for r in body.regions]
    record = service.from_regions(terrain_id, body.default_soil, regions, body.name)
    response.headers["Location"] = record["links"]["self"]
    return record


@router.get(
    "/{terrain_id}/soil-maps",
    response_model=list[SoilMapRecord],
    summary="The terrain's soil maps",
    responses={404: _PROBLEM},
)
def list_soil_maps(service: SoilMapServiceDep, terrain_id: str) -> list[dict[str, Any]]:
    return service.list_maps(terrain_id)


@router.get(
    "/{terrain_id}/soil-maps/{soil_map_id}",
    response_model=SoilMapRecord,
    summary="A soil map (with its class grid when asked)",
    responses={404: _PROBLEM},
)
def get_soil_map(
    service: SoilMapServiceDep,
    terrain_id: str,
    soil_map_id: str,
    classes: Annotated[bool, Query(description="include the class grid")] = False,
) -> dict[str, Any]:
    return service.get(terrain_id, soil_map_id, classes=classes)
