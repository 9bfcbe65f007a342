"""Terrains and the soil maps stored beside them (both immutable once stored).

Keys (:mod:`roverpath.store.keys`): ``P:terrain:{tid}`` (record, grid — the metadata —, the
elevations as tiles ``tile:{ti}:{tj}`` (:mod:`roverpath.store.tiles`), owner; a terrain stored
before tiles holds one ``elevation`` blob instead, read as it is), the staging hash
``P:terrain:{tid}:staging`` of a save in progress, ``P:terrain:{tid}:soilmap:{sid}`` and the
set ``P:terrain:{tid}:soilmaps``, and the owner's index ``P:owner:{oid}:terrains``.

Readers take what they need: :meth:`TerrainRepository.load` the whole grid,
:meth:`TerrainRepository.load_window` a window (a terrain of its own, optionally every
``step``-th cell), :meth:`TerrainRepository.load_in_frame` some windows inside a grid of the
terrain's own shape and frame (the start/goal check, a simulation's corridor),
:meth:`TerrainRepository.elevation_npy` the ``.npy`` bytes a band at a time; each fetches only
the tiles it touches, counted in :attr:`TerrainRepository.tiles_fetched`.

A terrain and its soil maps are kept until their owner deletes them (``terrain_ttl_s`` 0, the
default), or expire together ``terrain_ttl_s`` after the terrain was stored, last given a soil
map or last used by a plan (:meth:`TerrainRepository.renew`). A soil map can be deleted on its
own (:meth:`TerrainRepository.delete_soil_map`), and neither while an active plan uses it
(:meth:`TerrainRepository.active_plan_using`).

A store with a decode cache (a worker's) keeps decoded terrains and tiles: a cached one is
answered only after the terrain's ``owner`` field, read first, finds it still stored and still
the same owner's (:mod:`roverpath.store.cache`).
"""

from __future__ import annotations

import contextlib
import json
import mmap
import time
from collections.abc import Iterator
from dataclasses import replace
from typing import Any

import numpy as np
import redis
from numpy.typing import NDArray
from redis.client import Pipeline

from roverpath.store import codec
from roverpath.store.context import (
    PUBLIC_OWNER,
    StoreContext,
    as_bytes,
    as_str,
    expires_at,
    new_id,
    stored_bytes,
)
from roverpath.store.records import TERMINAL_STATUSES, TerrainRecord
from roverpath.store.tiles import (
    TILE_CELLS,
    TILE_CODEC,
    TileGrid,
    decode_tile,
    encode_tile,
    storage_dtype,
    tile_field,
)
from roverpath.terrain.decimate import block_mean, block_mean_of_bands
from roverpath.terrain.frames import window_origin_m
from roverpath.terrain.model import Terrain
from roverpath.terrain.soil_map import SoilMap

#: a save sends its tiles to the staging hash in commands of about this many bytes
STAGING_BATCH_BYTES = 16 << 20
#: a staging hash left by a save that died goes after this long
STAGING_TTL_S = 3600
#: a read asks for about this many bytes of decoded tiles per command
READ_BATCH_BYTES = 32 << 20


def _cells(
    elevation_m: NDArray[np.float64], grid: TileGrid, ti: int, tj: int
) -> NDArray[np.float64]:
    r0, r1, c0, c1 = grid.bounds(ti, tj)
    return elevation_m[r0:r1, c0:c1]


def lazy_zeros(shape: tuple[int, int]) -> NDArray[np.float64]:
    """A writable float64 array of zeros in an anonymous memory map: pages are resident only
    once written (no transparent huge pages), so a grid mostly left untouched costs little."""
    nbytes = max(1, shape[0] * shape[1] * 8)
    area = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    if hasattr(mmap, "MADV_NOHUGEPAGE"):
        area.madvise(mmap.MADV_NOHUGEPAGE)
    return np.frombuffer(area, dtype=np.float64, count=shape[0] * shape[1]).reshape(shape)


class TerrainRepository:
    """Terrains (compressed elevations and their record) and their soil maps."""

    def __init__(self, ctx: StoreContext, *, tile_cells: int = TILE_CELLS) -> None:
        self.ctx = ctx
        #: cells along a side of the tiles this repository writes (reads use the stored size)
        self.tile_cells = tile_cells
        #: tiles read from Redis by this repository (a whole terrain stored before tiles
        #: counts as one): what tests count to show a reader fetched only what it needs
        self.tiles_fetched = 0

    # --- terrains -------------------------------------------------------------------------
    def save(
        self, terrain: Terrain, *, name: str | None = None, owner: str = PUBLIC_OWNER
    ) -> TerrainRecord:
        """Store the terrain as tiles (:mod:`roverpath.store.tiles`), all of them or none.

        The tiles go to a staging hash first (in batches, so no one command carries the whole
        grid), then one transaction renames it into place with the record, grid and owner: a
        reader sees the terrain whole or not at all. A save that fails deletes its staging
        hash (and a process that dies leaves one that expires within the hour); its charge to
        the owner's ledger is undone as before."""
        ctx = self.ctx
        terrain_id = new_id()
        now = time.time()
        record: dict[str, Any] = {
            **terrain.summary(),
            "name": name,
            "created_at": now,
        }
        key = ctx.keys.terrain(terrain_id)
        staging = ctx.keys.terrain_staging(terrain_id)
        grid = TileGrid(terrain.rows, terrain.cols, self.tile_cells)
        meta = codec.tiled_grid(terrain, grid, storage_dtype(terrain.elevation_m, grid))
        fields: dict[str, str | bytes] = {
            "record": codec.dumps_json(record),
            "grid": codec.dumps_json(meta),
            "owner": owner,
        }
        tiles = {
            tile_field(ti, tj): encode_tile(
                _cells(terrain.elevation_m, grid, ti, tj), meta["dtype"]
            )
            for ti, tj in grid.all_tiles()
        }
        nbytes = stored_bytes(*fields.values(), *tiles.values())
        with ctx.charged(owner, f"terrain:{terrain_id}", nbytes, what="terrain"):
            try:
                self._write_staging(staging, tiles)
                with ctx.redis.pipeline(transaction=True) as pipe:
                    pipe.rename(staging, key)
                    pipe.hset(key, mapping=fields)  # type: ignore[arg-type]
                    if ctx.terrain_ttl_s > 0:
                        pipe.expire(key, ctx.terrain_ttl_s)
                    else:  # RENAME carried the staging hash's hour: keep the terrain instead
                        pipe.persist(key)
                    ctx.index(
                        pipe, ctx.keys.owner_terrains(owner), terrain_id, now, ctx.terrain_ttl_s
                    )
                    pipe.execute()
            except BaseException:
                with contextlib.suppress(redis.RedisError):
                    ctx.redis.delete(staging, key)
                raise
        return TerrainRecord(
            id=terrain_id, record=record, owner=owner, expires_at=ctx.expiries([key])[0]
        )

    def _write_staging(self, staging: str, tiles: dict[str, bytes]) -> None:
        batch: dict[str, bytes] = {}
        size = 0
        first = True
        for name, data in tiles.items():
            batch[name] = data
            size += len(data)
            if size >= STAGING_BATCH_BYTES:
                self._write_batch(staging, batch, first)
                batch, size, first = {}, 0, False
        if batch:
            self._write_batch(staging, batch, first)

    def _write_batch(self, staging: str, batch: dict[str, bytes], first: bool) -> None:
        with self.ctx.redis.pipeline(transaction=False) as pipe:
            pipe.hset(staging, mapping=batch)  # type: ignore[arg-type]
            if first:
                pipe.expire(staging, STAGING_TTL_S)
            pipe.execute()

    def delete(self, terrain_id: str) -> bool:
        """Delete a terrain (all its tiles) and its soil maps and release their storage; False
        when it is gone already. Plans on it keep their results; a plan still to run fails as
        terrain-gone."""
        ctx = self.ctx
        key = ctx.keys.terrain(terrain_id)
        owner_raw = ctx.redis.hget(key, "owner")
        if owner_raw is None:
            return False
        owner = as_str(owner_raw)
        soil_ids = [as_str(v) for v in ctx.redis.smembers(ctx.keys.soil_maps(terrain_id))]
        # one DEL (atomic by itself), not MULTI: Redis 7 refuses every MULTI while it is full,
        # and deleting is what frees it; the index entry would also drop out when next read
        deleted = ctx.redis.delete(
            key,
            ctx.keys.soil_maps(terrain_id),
            *(ctx.keys.soil_map(terrain_id, sid) for sid in soil_ids),
        )
        ctx.redis.zrem(ctx.keys.owner_terrains(owner), terrain_id)
        ctx.quota.release(
            owner,
            [f"terrain:{terrain_id}", *(f"terrain:{terrain_id}:soilmap:{sid}" for sid in soil_ids)],
        )
        if ctx.cache is not None:
            ctx.cache.discard(key)
            ctx.cache.discard_prefix(key + "#")
        return bool(deleted)

    def get_record(self, terrain_id: str) -> TerrainRecord | None:
        key = self.ctx.keys.terrain(terrain_id)
        # not MULTI: Redis refuses every MULTI while it is full, and reads must keep working
        with self.ctx.redis.pipeline(transaction=False) as pipe:
            pipe.hmget(key, ["record", "owner"])
            pipe.pttl(key)
            (raw, owner), pttl = pipe.execute()
        if raw is None:
            return None
        return TerrainRecord(
            id=terrain_id,
            record=json.loads(raw),
            owner=as_str(owner) if owner else PUBLIC_OWNER,
            expires_at=expires_at(int(pttl)),
        )

    def owned(self, owner: str, limit: int) -> list[TerrainRecord]:
        """The owner's terrains that still exist, newest first, at most ``limit``."""
        keys = self.ctx.keys
        ids, rows = self.ctx.read_index(
            keys.owner_terrains(owner),
            limit,
            lambda pipe, tid: pipe.hmget(keys.terrain(tid), ["record"]),
        )
        out = []
        expiries = self.ctx.expiries([keys.terrain(tid) for tid in ids])
        for tid, (raw,), expiry in zip(ids, rows, expiries, strict=True):
            if raw is not None:
                out.append(
                    TerrainRecord(id=tid, record=json.loads(raw), owner=owner, expires_at=expiry)
                )
        return out

    def grid(self, terrain_id: str) -> dict[str, Any] | None:
        """The terrain's metadata (``grid``: rows, cols, resolution, origin, CRS, transform, z
        range, tile size, storage dtype), without its elevations; None when it is gone. A
        terrain stored before tiles answers its rows and cols but no ``tile_cells``."""
        meta = self._meta(self.ctx.keys.terrain(terrain_id))
        return None if meta is None else meta[0]

    def load(self, terrain_id: str) -> Terrain | None:
        """The terrain, decoded; None when it expired or was deleted. With a decode cache, a
        terrain decoded before is answered from it once its ``owner`` field shows it is still
        stored and the same owner's."""
        ctx = self.ctx
        key = ctx.keys.terrain(terrain_id)
        cache = ctx.cache
        if cache is not None:
            hit = cache.peek(key)
            if hit is not None:
                stored_owner = ctx.redis.hget(key, "owner")
                if stored_owner is not None and as_str(stored_owner) == hit[1]:
                    terrain: Terrain = hit[0]
                    return terrain
                cache.discard(key)
                if stored_owner is None:
                    return None
        meta = self._meta(key)
        if meta is None:
            return None
        grid, owner = meta
        if "tile_cells" not in grid:
            loaded = self._load_blob(key, grid)
        else:
            tiles = TileGrid(int(grid["rows"]), int(grid["cols"]), int(grid["tile_cells"]))
            elevation = np.empty((tiles.rows, tiles.cols), dtype=np.float64)
            if not self._fill(key, grid, owner, elevation, (0, tiles.rows, 0, tiles.cols), False):
                return None
            elevation.setflags(write=False)
            loaded = codec.stored_terrain(grid, elevation)
        if loaded is not None and cache is not None:
            cache.put(key, loaded, owner, int(loaded.elevation_m.nbytes))
        return loaded

    def load_window(
        self, terrain_id: str, row0: int, row1: int, col0: int, col1: int, *, step: int = 1
    ) -> Terrain | None:
        """Rows ``row0 … row1 − 1`` × cols ``col0 … col1 − 1`` of the terrain (every
        ``step``-th of each) as a terrain of its own: resolution ``step·d``, its ``origin_m``
        the map point of its own lower-left cell (:func:`roverpath.terrain.frames.
        window_origin_m`), its DEM frame that cell's centre; ``metadata["window_rc"]`` says
        where it lies in the terrain. Reads only the tiles the window touches (a terrain stored
        before tiles is decoded whole). None when the terrain is gone; ValueError for a window
        not inside the grid."""
        key = self.ctx.keys.terrain(terrain_id)
        meta = self._meta(key)
        if meta is None:
            return None
        grid, owner = meta
        rows, cols = int(grid["rows"]), int(grid["cols"])
        if not (0 <= row0 < row1 <= rows and 0 <= col0 < col1 <= cols and step >= 1):
            raise ValueError(
                f"the window rows {row0}–{row1}, cols {col0}–{col1} (step {step}) is not "
                f"inside the {rows}×{cols} grid"
            )
        whole = self._whole_held(key, grid, owner)
        if whole is None and "tile_cells" not in grid:
            return None
        if whole is not None:
            block = np.array(whole.elevation_m[row0:row1, col0:col1], dtype=np.float64)
        else:
            block = np.empty((row1 - row0, col1 - col0), dtype=np.float64)
            if not self._fill(key, grid, owner, block, (row0, row1, col0, col1), True):
                return None
        cells = np.ascontiguousarray(block[::step, ::step])
        cells.setflags(write=False)
        last_row = row0 + (cells.shape[0] - 1) * step
        origin = window_origin_m(
            (float(grid["origin_m"][0]), float(grid["origin_m"][1])),
            float(grid["resolution_m"]),
            rows,
            last_row,
            col0,
        )
        return replace(
            codec.stored_terrain(grid, cells),
            resolution_m=float(grid["resolution_m"]) * step,
            origin_m=origin,
            metadata={
                **dict(grid.get("metadata") or {}),
                "window_rc": [row0, row1, col0, col1],
                "window_step": step,
            },
        )

    def load_in_frame(
        self, terrain_id: str, windows: list[tuple[int, int, int, int]]
    ) -> tuple[Terrain, list[tuple[int, int, int, int]]] | None:
        """The terrain in its own DEM frame and shape with only the tiles that hold any cell of
        ``windows`` ((row0, row1, col0, col1) each, ends exclusive, clipped to the grid) read
        from the store: every other cell is 0.0, not the terrain's elevation. For a reader that
        stays inside the windows and must see the very same numbers at the very same
        coordinates as on the whole terrain (the start/goal check, a candidate's simulation).

        The grid lives in an anonymous memory map the kernel fills with zero pages on demand,
        so its resident size is the tiles read, not the grid (transparent huge pages are
        turned off for it, which would otherwise commit 2 MiB per touch). Answers the terrain
        and the tile windows actually filled (whole tiles, a superset of ``windows``); None
        when the terrain is gone. A terrain stored before tiles is decoded whole."""
        key = self.ctx.keys.terrain(terrain_id)
        meta = self._meta(key)
        if meta is None:
            return None
        grid, owner = meta
        rows, cols = int(grid["rows"]), int(grid["cols"])
        if "tile_cells" not in grid:
            whole = self._load_blob(key, grid)
            return None if whole is None else (whole, [(0, rows, 0, cols)])
        tiles = TileGrid(rows, cols, int(grid["tile_cells"]))
        wanted: list[tuple[int, int]] = []
        for r0, r1, c0, c1 in windows:
            r0, r1 = max(0, r0), min(rows, r1)
            c0, c1 = max(0, c0), min(cols, c1)
            if r0 < r1 and c0 < c1:
                wanted.extend(t for t in tiles.tiles_for(r0, r1, c0, c1) if t not in wanted)
        elevation = lazy_zeros((rows, cols))
        whole = self._cached_whole(key, owner)
        filled = [tiles.bounds(ti, tj) for ti, tj in wanted]
        if whole is not None:
            for r0, r1, c0, c1 in filled:
                elevation[r0:r1, c0:c1] = whole.elevation_m[r0:r1, c0:c1]
        elif not self._fill_tiles(key, grid, owner, elevation, wanted, (0, 0), True):
            return None
        elevation.setflags(write=False)
        terrain = codec.stored_terrain(grid, elevation)
        return replace(terrain, metadata={**terrain.metadata, "tiles_rc": filled}), filled

    def frame(self, terrain_id: str) -> Terrain | None:
        """The terrain's frame, shape, CRS and metadata without reading any elevation (every
        cell 0.0, :meth:`load_in_frame` with no window): for converting points between its
        frames; None when it is gone."""
        loaded = self.load_in_frame(terrain_id, [])
        return None if loaded is None else loaded[0]

    # --- reading tiles ----------------------------------------------------------------------
    def _meta(self, key: str) -> tuple[dict[str, Any], str] | None:
        raw, owner = self.ctx.redis.hmget(key, ["grid", "owner"])
        if raw is None:
            return None
        grid = dict(json.loads(raw))
        if "rows" not in grid:  # stored before tiles: rows and cols from the record
            record = self.ctx.redis.hget(key, "record")
            if record is None:
                return None
            summary = json.loads(record)
            grid["rows"], grid["cols"] = int(summary["rows"]), int(summary["cols"])
        return grid, as_str(owner or "")

    def _cached_whole(self, key: str, owner: str) -> Terrain | None:
        cache = self.ctx.cache
        hit = None if cache is None else cache.peek(key)
        if hit is None or hit[1] != owner:
            return None
        terrain: Terrain = hit[0]
        return terrain

    def _whole_held(self, key: str, grid: dict[str, Any], owner: str) -> Terrain | None:
        """The whole terrain where a reader takes it instead of tiles: a worker's cached one,
        or a terrain stored before tiles (decoded whole); None otherwise, or when that one is
        gone."""
        whole = self._cached_whole(key, owner)
        if whole is None and "tile_cells" not in grid:
            whole = self._load_blob(key, grid)
        return whole

    def _load_blob(self, key: str, grid: dict[str, Any]) -> Terrain | None:
        """A terrain stored before tiles: its one ``elevation`` field, decoded whole."""
        raw = self.ctx.redis.hget(key, "elevation")
        if raw is None:
            return None
        self.tiles_fetched += 1
        return codec.rebuild_terrain(grid, codec.unpack_elevation(as_bytes(raw)))

    def _fill(
        self,
        key: str,
        grid: dict[str, Any],
        owner: str,
        out: NDArray[np.float64],
        window: tuple[int, int, int, int],
        cache_tiles: bool,
    ) -> bool:
        """Write the cells of ``window`` into ``out`` (its shape) from the tiles; False when a
        tile is gone (the terrain was deleted or expired meanwhile)."""
        row0, row1, col0, col1 = window
        tiles = TileGrid(int(grid["rows"]), int(grid["cols"]), int(grid["tile_cells"]))
        wanted = list(tiles.tiles_for(row0, row1, col0, col1))
        return self._fill_tiles(key, grid, owner, out, wanted, (row0, col0), cache_tiles, window)

    def _fill_tiles(
        self,
        key: str,
        grid: dict[str, Any],
        owner: str,
        out: NDArray[np.float64],
        wanted: list[tuple[int, int]],
        offset: tuple[int, int],
        cache_tiles: bool,
        clip: tuple[int, int, int, int] | None = None,
    ) -> bool:
        """Decode the ``wanted`` tiles into ``out`` (whose cell [0, 0] is the terrain's
        ``offset``), each clipped to ``clip``; in batches of :data:`READ_BATCH_BYTES` so no
        reply holds the whole grid. Tiles a worker's cache holds are not fetched; fetched ones
        are kept there when ``cache_tiles`` (a whole-terrain read caches the terrain instead)."""
        tiles = TileGrid(int(grid["rows"]), int(grid["cols"]), int(grid["tile_cells"]))
        dtype = str(grid["dtype"])
        if grid.get("tile_codec") != TILE_CODEC:
            raise ValueError(
                f"a stored terrain uses the unknown tile codec {grid.get('tile_codec')!r}"
            )
        cache = self.ctx.cache
        r_clip = clip or (0, tiles.rows, 0, tiles.cols)

        def place(ti: int, tj: int, cells: NDArray[np.float64]) -> None:
            r0, r1, c0, c1 = tiles.bounds(ti, tj)
            a0, a1 = max(r0, r_clip[0]), min(r1, r_clip[1])
            b0, b1 = max(c0, r_clip[2]), min(c1, r_clip[3])
            out[a0 - offset[0] : a1 - offset[0], b0 - offset[1] : b1 - offset[1]] = cells[
                a0 - r0 : a1 - r0, b0 - c0 : b1 - c0
            ]

        missing: list[tuple[int, int]] = []
        for ti, tj in wanted:
            hit = None if cache is None else cache.peek(f"{key}#{tile_field(ti, tj)}")
            if hit is not None and hit[1] == owner:
                place(ti, tj, hit[0])
            else:
                missing.append((ti, tj))
        per_batch = max(1, READ_BATCH_BYTES // (tiles.tile_cells**2 * 8))
        for i in range(0, len(missing), per_batch):
            batch = missing[i : i + per_batch]
            got = self.ctx.redis.hmget(key, [tile_field(ti, tj) for ti, tj in batch])
            raw = [r for r in got if r is not None]
            if len(raw) < len(batch):
                return False
            self.tiles_fetched += len(batch)
            for (ti, tj), data in zip(batch, raw, strict=True):
                r0, r1, c0, c1 = tiles.bounds(ti, tj)
                cells = decode_tile(as_bytes(data), (r1 - r0, c1 - c0), dtype)
                place(ti, tj, cells)
                if cache_tiles and cache is not None:
                    cells.setflags(write=False)
                    cache.put(f"{key}#{tile_field(ti, tj)}", cells, owner, int(cells.nbytes))
        return True

    def elevation_npy(self, terrain_id: str) -> Iterator[bytes] | None:
        """The terrain's elevations as the bytes of a ``.npy`` file of float64 (NaN = nodata),
        in pieces: the header, then one band of tile rows at a time, so the whole grid is never
        held decoded; the compressed tiles are read first, in one command (a terrain deleted
        meanwhile cannot cut the file short). None when the terrain is gone."""
        key = self.ctx.keys.terrain(terrain_id)
        meta = self._meta(key)
        if meta is None:
            return None
        grid, _ = meta
        rows, cols = int(grid["rows"]), int(grid["cols"])
        header = codec.npy_header((rows, cols))
        if "tile_cells" not in grid:
            whole = self._load_blob(key, grid)
            if whole is None:
                return None
            return iter([header, np.ascontiguousarray(whole.elevation_m, dtype="<f8").tobytes()])
        tiles = TileGrid(rows, cols, int(grid["tile_cells"]))
        names = [tile_field(ti, tj) for ti, tj in tiles.all_tiles()]
        got = self.ctx.redis.hmget(key, names)
        raw = [r for r in got if r is not None]
        if len(raw) < len(names):
            return None
        self.tiles_fetched += len(names)
        dtype = str(grid["dtype"])

        def pieces() -> Iterator[bytes]:
            yield header
            for ti in range(tiles.tile_rows):
                r0, r1, _, _ = tiles.bounds(ti, 0)
                band = np.empty((r1 - r0, cols), dtype="<f8")
                for tj in range(tiles.tile_cols):
                    _, _, c0, c1 = tiles.bounds(ti, tj)
                    data = as_bytes(raw[ti * tiles.tile_cols + tj])
                    band[:, c0:c1] = decode_tile(data, (r1 - r0, c1 - c0), dtype)
                    raw[ti * tiles.tile_cols + tj] = b""  # let the compressed tile go
                yield band.tobytes()

        return pieces()

    def block_mean(self, terrain_id: str, step: int) -> NDArray[np.float64] | None:
        """:func:`roverpath.terrain.decimate.block_mean` of the terrain's elevations, read one
        row of tiles at a time (each tile fetched once, and only that row's decoded tiles held
        beside the result): a reader's memory is one band of the grid, not the grid. None when
        the terrain is gone (also when it goes midway). A terrain stored before tiles is
        decoded whole."""
        key = self.ctx.keys.terrain(terrain_id)
        meta = self._meta(key)
        if meta is None:
            return None
        grid, owner = meta
        rows, cols = int(grid["rows"]), int(grid["cols"])
        whole = self._whole_held(key, grid, owner)
        if whole is None and "tile_cells" not in grid:
            return None
        if whole is not None:
            return block_mean(whole.elevation_m, step)
        tiles = TileGrid(rows, cols, int(grid["tile_cells"]))
        gone = False

        def bands() -> Iterator[NDArray[np.float64]]:
            nonlocal gone
            for ti in range(tiles.tile_rows):
                r0, r1, _, _ = tiles.bounds(ti, 0)
                band = np.empty((r1 - r0, cols), dtype=np.float64)
                if not self._fill(key, grid, owner, band, (r0, r1, 0, cols), False):
                    gone = True
                    return
                yield band

        try:
            out = block_mean_of_bands(bands(), rows, cols, step)
        except ValueError:
            if gone:
                return None
            raise
        return out

    def renew(self, pipe: Pipeline, terrain_id: str, soil_map_ids: list[str]) -> None:
        """Queue on ``pipe`` a full ``terrain_ttl_s`` for the terrain, its soil-map index and
        each of ``soil_map_ids``: the one place a terrain's use renews what comes with it, so a
        soil map (or orthoimage) never expires before the terrain it belongs to (nor before a
        plan on it)."""
        keys = self.ctx.keys
        image_ids = [as_str(v) for v in self.ctx.redis.smembers(keys.images(terrain_id))]
        for k in (
            keys.terrain(terrain_id),
            keys.soil_maps(terrain_id),
            *(keys.soil_map(terrain_id, sid) for sid in soil_map_ids),
            keys.images(terrain_id),
            *(keys.image(terrain_id, iid) for iid in image_ids),
        ):
            self.ctx.expire_terrain(pipe, k)

    def soil_map_ids(self, terrain_id: str) -> list[str]:
        """The ids of the terrain's soil maps, sorted."""
        return sorted(
            as_str(v) for v in self.ctx.redis.smembers(self.ctx.keys.soil_maps(terrain_id))
        )

    # --- soil maps (beside a terrain, immutable once stored) ------------------------------
    def save_soil_map(
        self, terrain_id: str, soil_map: SoilMap, *, name: str | None = None
    ) -> dict[str, Any] | None:
        """Store a soil map of the terrain; None when the terrain is gone."""
        ctx = self.ctx
        soil_map_id = new_id()
        record = {
            "id": soil_map_id,
            "terrain_id": terrain_id,
            "name": name,
            **soil_map.to_dict(),
            "created_at": time.time(),
        }
        key = ctx.keys.soil_map(terrain_id, soil_map_id)
        index = ctx.keys.soil_maps(terrain_id)
        owner_raw = ctx.redis.hget(ctx.keys.terrain(terrain_id), "owner")
        if owner_raw is None:
            return None
        fields: dict[str, str | bytes] = {
            "record": codec.dumps_json(record),
            "classes": codec.pack_array(np.asarray(soil_map.classes, dtype=np.uint8)),
        }
        charge = ctx.charged(
            as_str(owner_raw),
            f"terrain:{terrain_id}:soilmap:{soil_map_id}",
            stored_bytes(*fields.values(), soil_map_id),
            what="soil map",
        )
        soil_map_ids = [*self.soil_map_ids(terrain_id), soil_map_id]
        with charge, ctx.redis.pipeline(transaction=True) as pipe:
            pipe.hset(key, mapping=fields)  # type: ignore[arg-type]
            pipe.sadd(index, soil_map_id)
            self.renew(pipe, terrain_id, soil_map_ids)
            pipe.execute()
        return record

    def get_soil_map_record(self, terrain_id: str, soil_map_id: str) -> dict[str, Any] | None:
        raw = self.ctx.redis.hget(self.ctx.keys.soil_map(terrain_id, soil_map_id), "record")
        return None if raw is None else dict(json.loads(raw))

    def load_soil_map(self, terrain_id: str, soil_map_id: str) -> SoilMap | None:
        raw_record, raw_classes = self.ctx.redis.hmget(
            self.ctx.keys.soil_map(terrain_id, soil_map_id), ["record", "classes"]
        )
        if raw_record is None or raw_classes is None:
            return None
        record = json.loads(raw_record)
        legend = {int(k): str(v) for k, v in record["legend"].items()}
        return SoilMap(
            classes=codec.unpack_array(as_bytes(raw_classes)),
            legend=legend,
            resolution_m=float(record["resolution_m"]),
        )

    def soil_maps(self, terrain_id: str) -> list[dict[str, Any]]:
        """The records of the terrain's soil maps, oldest first."""
        ids = self.soil_map_ids(terrain_id)
        records = [self.get_soil_map_record(terrain_id, i) for i in ids]
        return sorted((r for r in records if r), key=lambda r: float(r["created_at"]))

    def soil_map_expires_at(self, terrain_id: str, soil_map_id: str) -> str | None:
        """When the soil map expires (ISO-8601 UTC); None when it is kept (or gone)."""
        return self.ctx.expiries([self.ctx.keys.soil_map(terrain_id, soil_map_id)])[0]

    def delete_soil_map(self, terrain_id: str, soil_map_id: str) -> bool:
        """Delete one soil map of the terrain and release its storage; False when it is gone.
        Plans that used it keep their results. The caller checks first that no active plan
        uses it (:meth:`active_plan_using`)."""
        ctx = self.ctx
        owner_raw = ctx.redis.hget(ctx.keys.terrain(terrain_id), "owner")
        # DEL first and alone (allowed when Redis is full; it frees memory), then the index
        deleted = ctx.redis.delete(ctx.keys.soil_map(terrain_id, soil_map_id))
        ctx.redis.srem(ctx.keys.soil_maps(terrain_id), soil_map_id)
        if owner_raw is not None:
            ctx.quota.release(as_str(owner_raw), [f"terrain:{terrain_id}:soilmap:{soil_map_id}"])
        return bool(deleted)

    def active_plan_using(self, terrain_id: str, soil_map_id: str | None = None) -> str | None:
        """The id of a plan not finished (queued, planning, simulating) on the terrain (with
        ``soil_map_id``: one that uses that soil map); None when there is none. Reads the
        active index (:attr:`~roverpath.store.keys.KeyLayout.active_plans`): O(active plans)."""
        ctx = self.ctx
        members: list[Any] = list(ctx.redis.zrange(ctx.keys.active_plans, 0, -1))
        ids = [as_str(m) for m in members]
        if not ids:
            return None
        with ctx.redis.pipeline(transaction=False) as pipe:
            for pid in ids:
                pipe.hmget(ctx.keys.plan(pid), ["status", "terrain_id", "request"])
            rows = pipe.execute()
        for pid, (status, tid, request) in zip(ids, rows, strict=True):
            if status is None or as_str(status) in TERMINAL_STATUSES:
                continue
            if tid is None or as_str(tid) != terrain_id:
                continue
            if soil_map_id is None:
                return pid
            uses = json.loads(request or "{}").get("soil_map_id")
            if uses == soil_map_id:
                return pid
        return None
