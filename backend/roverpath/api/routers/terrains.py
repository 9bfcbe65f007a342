"""/api/v1/terrains: upload a DEM, make a fractal one, read a terrain and its elevations.

The routes are plain ``def``: reading a DEM is CPU work, and FastAPI runs ``def`` routes in its
thread pool, never on the event loop.
"""

from __future__ import annotations

import io
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, File, Form, Query, Response, UploadFile
from fastapi.responses import StreamingResponse

from roverpath.api.deps import (
    IdempotencyKey,
    ImageServiceDep,
    SoilMapServiceDep,
    TerrainServiceDep,
)
from roverpath.api.schemas import (
    Elevation,
    FractalRequest,
    OrthoimageRecord,
    Problem,
    SoilMapRecord,
    SoilRegionsRequest,
    Terrain,
    TerrainList,
)
from roverpath.services.images import npy_bytes, png_bytes
from roverpath.terrain.decimate import decimate
from roverpath.terrain.io import SUPPORTED_FORMATS_TEXT
from roverpath.terrain.window import parse_bbox

router = APIRouter(prefix="/terrains", tags=["terrains"])

_PROBLEM = {"model": Problem, "content": {"application/problem+json": {}}}
#: a binary answer (PNG, .npy): bytes, in the form client generators read
_BINARY = {"schema": {"type": "string", "format": "binary"}}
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
    "keys), newest first; deleted (and expired) ones drop out.",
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
    description="Deletes the terrain with its soil maps and orthoimages and frees their storage "
    "(GET /api/v1/usage). Finished plans made on it keep their results. While a plan on it "
    "has not finished the answer is 409 naming that plan: cancel it first (POST "
    "/api/v1/plans/{id}/cancel) or wait for it.",
    responses={404: _PROBLEM, 409: _PROBLEM},
)
def delete_terrain(service: TerrainServiceDep, terrain_id: str) -> Response:
    service.delete(terrain_id)
    return Response(status_code=204)


@router.get(
    "/{terrain_id}/elevation",
    response_model=Elevation,
    summary="The elevation grid",
    description="JSON rows (row 0 the northern edge, null = nodata), or with `format=npy` "
    "the float64 array as a `.npy` file (NaN = nodata). With `max_side=N` a coarser grid of "
    "at most N cells a side: the mean of each step × step block of cells that hold data, "
    "blocks anchored at the south-west corner; its `step`, `resolution_m` and `offset_m` (the "
    "DEM-frame position of the centre of its lower-left cell) are in the JSON, and in the "
    "headers `X-Elevation-Step`, `X-Elevation-Resolution-M` and `X-Elevation-Offset-M` (x,y) "
    "of the npy answer.",
    responses={404: _PROBLEM, 200: {"content": {"application/x-npy": _BINARY}}},
)
def get_elevation(
    service: TerrainServiceDep,
    terrain_id: str,
    format: Annotated[Literal["json", "npy"], Query(description="json or npy")] = "json",
    max_side: Annotated[
        int | None, Query(ge=2, le=65536, description="at most this many cells a side")
    ] = None,
) -> Any:
    record = service.get(terrain_id)
    rows_n, cols_n = int(record.record["rows"]), int(record.record["cols"])
    whole = max_side is None or max(rows_n, cols_n) <= max_side
    if format == "npy" and whole:  # streamed from the stored tiles, one band of rows at a time
        return StreamingResponse(
            service.elevation_npy(terrain_id),
            media_type="application/x-npy",
            headers={
                "Content-Disposition": f'attachment; filename="{terrain_id}.npy"',
                "X-Elevation-Step": "1",
                "X-Elevation-Resolution-M": repr(float(record.record["resolution_m"])),
                "X-Elevation-Offset-M": "0.0,0.0",
            },
        )
    if whole:
        terrain = service.load(terrain_id)
        grid = decimate(terrain.elevation_m, terrain.resolution_m, None)
    else:  # block means from the stored tiles, one row of tiles at a time
        assert max_side is not None
        grid = service.decimated(terrain_id, max_side)
    if format == "npy":
        buffer = io.BytesIO()
        np.save(buffer, np.asarray(grid.elevation_m), allow_pickle=False)
        return Response(
            buffer.getvalue(),
            media_type="application/x-npy",
            headers={
                "Content-Disposition": f'attachment; filename="{terrain_id}.npy"',
                "X-Elevation-Step": str(grid.step),
                "X-Elevation-Resolution-M": repr(grid.resolution_m),
                "X-Elevation-Offset-M": f"{grid.offset_m[0]!r},{grid.offset_m[1]!r}",
            },
        )
    z = grid.elevation_m
    rows = np.where(np.isfinite(z), np.round(z, 6), np.nan).tolist()
    cells = [[None if v != v else v for v in row] for row in rows]  # NaN → null
    return {
        "id": terrain_id,
        "rows": int(z.shape[0]),
        "cols": int(z.shape[1]),
        "resolution_m": grid.resolution_m,
        "origin_m": list(record.record.get("origin_m") or [0.0, 0.0]),
        "step": grid.step,
        "offset_m": list(grid.offset_m),
        "z_min_m": record.record["z_min_m"],
        "z_max_m": record.record["z_max_m"],
        "elevation_m": cells,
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
    legend: Annotated[str, Form(min_length=1, max_length=4000, description="'0=preset,1=preset'")],
) -> dict[str, Any]:
    record = service.upload(terrain_id, file.file, file.filename or "", legend)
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


@router.delete(
    "/{terrain_id}/soil-maps/{soil_map_id}",
    status_code=204,
    summary="Delete a soil map",
    description="Deletes the soil map and frees its storage (GET /api/v1/usage); the terrain "
    "and its other soil maps stay, and finished plans that used it keep their results. While "
    "a plan that uses it has not finished the answer is 409 naming that plan: cancel it first "
    "(POST /api/v1/plans/{id}/cancel) or wait for it.",
    responses={404: _PROBLEM, 409: _PROBLEM},
    response_class=Response,
)
def delete_soil_map(service: SoilMapServiceDep, terrain_id: str, soil_map_id: str) -> Response:
    service.delete(terrain_id, soil_map_id)
    return Response(status_code=204)


# --- orthoimages (services/images.py) -------------------------------------------------------
@router.post(
    "/{terrain_id}/images",
    status_code=201,
    response_model=OrthoimageRecord,
    summary="Upload an orthoimage beside the DEM",
    description="Multipart `file`: a GeoTIFF, greyscale or RGB (1–4 bands, the 2nd or 4th "
    "alpha), uint8, uint16 or float, in the DTM's CRS or one PROJ can reproject from. It is "
    "read in the same confined reader as DEMs and resampled onto the terrain's grid (one RGBA "
    "pixel per cell). 422 when it is not a GeoTIFF, has more than 4 bands or too many pixels, "
    "has no CRS while the terrain has one (or one while the terrain has none), or overlaps "
    "none of the terrain. Charged to the storage quota; deleted with the terrain.",
    responses={404: _PROBLEM, 413: _PROBLEM, 422: _PROBLEM, 429: _PROBLEM},
)
def upload_image(
    service: ImageServiceDep,
    response: Response,
    terrain_id: str,
    file: Annotated[UploadFile, File(description="the orthoimage GeoTIFF")],
) -> dict[str, Any]:
    record = service.upload(terrain_id, file.file, file.filename or "")
    response.headers["Location"] = record["links"]["self"]
    return record


@router.get(
    "/{terrain_id}/images",
    response_model=list[OrthoimageRecord],
    summary="The terrain's orthoimages",
    responses={404: _PROBLEM},
)
def list_images(service: ImageServiceDep, terrain_id: str) -> list[dict[str, Any]]:
    return service.list_images(terrain_id)


@router.get(
    "/{terrain_id}/images/{image_id}",
    response_model=OrthoimageRecord,
    summary="An orthoimage's record",
    responses={404: _PROBLEM},
)
def get_image(service: ImageServiceDep, terrain_id: str, image_id: str) -> dict[str, Any]:
    return service.get(terrain_id, image_id)


@router.get(
    "/{terrain_id}/images/{image_id}/pixels",
    summary="An orthoimage's pixels on the terrain's grid",
    description="RGBA, row 0 north, one pixel per terrain cell (A = 0 where the image does not "
    "cover the cell): a PNG, or with `format=npy` a (rows, cols, 4) uint8 array. With "
    "`max_side=N` on the same coarser grid as `GET …/elevation?max_side=N` (the mean colour of "
    "each block's covered cells; header `X-Image-Step`).",
    responses={
        404: _PROBLEM,
        200: {"content": {"image/png": _BINARY, "application/x-npy": _BINARY}},
    },
    response_class=Response,
)
def get_image_pixels(
    service: ImageServiceDep,
    terrain_id: str,
    image_id: str,
    format: Annotated[Literal["png", "npy"], Query(description="png or npy")] = "png",
    max_side: Annotated[
        int | None, Query(ge=2, le=65536, description="at most this many pixels a side")
    ] = None,
) -> Response:
    rgba, step = service.pixels(terrain_id, image_id, max_side)
    headers = {"X-Image-Step": str(step)}
    if format == "npy":
        return Response(npy_bytes(rgba), media_type="application/x-npy", headers=headers)
    return Response(png_bytes(rgba), media_type="image/png", headers=headers)
