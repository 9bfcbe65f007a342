"""Orthoimages stored beside a terrain (immutable once stored).

Keys: ``P:terrain:{tid}:image:{iid}`` (a hash: ``record``, JSON; ``rgba``, the
(rows, cols, 4) uint8 pixels on the terrain's grid as compressed ``.npy``) and the set
``P:terrain:{tid}:images`` of the terrain's image ids. Each is charged to the terrain owner's
storage ledger as ``terrain:{tid}:image:{iid}`` (:mod:`roverpath.store.quota`) and deleted,
with its charge released, when the terrain is deleted (:meth:`ImageRepository.delete_all`).

Expiry: an image never outlives its terrain and lives as long as it while it is looked at: it
is stored with the terrain's remaining TTL, and every read of the terrain's images sets theirs
to the terrain's again (a plan renews the terrain, and the viewer lists the images of every
terrain it shows). A terrain kept without expiry (``terrain_ttl_s`` 0) keeps its images so too.
"""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from roverpath.store import codec
from roverpath.store.context import StoreContext, as_bytes, as_str, new_id, stored_bytes


class ImageRepository:
    def __init__(self, ctx: StoreContext) -> None:
        self.ctx = ctx

    def _key(self, terrain_id: str, image_id: str) -> str:
        return self.ctx.keys.image(terrain_id, image_id)

    def _index(self, terrain_id: str) -> str:
        return self.ctx.keys.images(terrain_id)

    @staticmethod
    def ledger_record(terrain_id: str, image_id: str) -> str:
        return f"terrain:{terrain_id}:image:{image_id}"

    def save(
        self, terrain_id: str, rgba: NDArray[np.uint8], record: dict[str, Any]
    ) -> dict[str, Any] | None:
        """Store an image of the terrain; None when the terrain is gone."""
        ctx = self.ctx
        image_id = new_id()
        record = {**record, "id": image_id, "terrain_id": terrain_id, "created_at": time.time()}
        terrain_key = ctx.keys.terrain(terrain_id)
        owner_raw = ctx.redis.hget(terrain_key, "owner")
        ttl_ms = int(ctx.redis.pttl(terrain_key))
        if owner_raw is None or ttl_ms == -2:
            return None
        fields: dict[str, str | bytes] = {
            "record": codec.dumps_json(record),
            "rgba": codec.pack_array(np.asarray(rgba, dtype=np.uint8)),
        }
        key, index = self._key(terrain_id, image_id), self._index(terrain_id)
        ttl_ms = ttl_ms if ttl_ms > 0 else ctx.terrain_ttl_s * 1000
        charge = ctx.charged(
            as_str(owner_raw),
            self.ledger_record(terrain_id, image_id),
            stored_bytes(*fields.values(), image_id),
            what="orthoimage",
        )
        with charge, ctx.redis.pipeline(transaction=True) as pipe:
            pipe.hset(key, mapping=fields)  # type: ignore[arg-type]
            pipe.sadd(index, image_id)
            if ttl_ms > 0:  # else kept like its terrain (no expiry)
                pipe.pexpire(key, ttl_ms)
                pipe.pexpire(index, ttl_ms)
            pipe.execute()
        return record

    def ids(self, terrain_id: str) -> list[str]:
        return sorted(as_str(v) for v in self.ctx.redis.smembers(self._index(terrain_id)))

    def _renew(self, terrain_id: str, image_ids: list[str]) -> None:
        ttl_ms = int(self.ctx.redis.pttl(self.ctx.keys.terrain(terrain_id)))
        if ttl_ms <= 0:
            return
        with self.ctx.redis.pipeline(transaction=False) as pipe:
            for key in (self._index(terrain_id), *(self._key(terrain_id, i) for i in image_ids)):
                pipe.pexpire(key, ttl_ms)
            pipe.execute()

    def records(self, terrain_id: str) -> list[dict[str, Any]]:
        """The terrain's image records, oldest first (their expiry follows the terrain's)."""
        ids = self.ids(terrain_id)
        self._renew(terrain_id, ids)
        raws = [self.ctx.redis.hget(self._key(terrain_id, i), "record") for i in ids]
        records = [dict(json.loads(r)) for r in raws if r is not None]
        return sorted(records, key=lambda r: float(r["created_at"]))

    def get_record(self, terrain_id: str, image_id: str) -> dict[str, Any] | None:
        raw = self.ctx.redis.hget(self._key(terrain_id, image_id), "record")
        return None if raw is None else dict(json.loads(raw))

    def load(self, terrain_id: str, image_id: str) -> NDArray[np.uint8] | None:
        raw = self.ctx.redis.hget(self._key(terrain_id, image_id), "rgba")
        if raw is None:
            return None
        self._renew(terrain_id, [image_id])
        return np.asarray(codec.unpack_array(as_bytes(raw)))

    def delete_all(self, terrain_id: str) -> None:
        """Delete the terrain's images and release their storage (the terrain is going)."""
        ctx = self.ctx
        ids = self.ids(terrain_id)
        owner_raw = ctx.redis.hget(ctx.keys.terrain(terrain_id), "owner")
        ctx.redis.delete(self._index(terrain_id), *(self._key(terrain_id, i) for i in ids))
        if owner_raw is not None and ids:
            ctx.quota.release(as_str(owner_raw), [self.ledger_record(terrain_id, i) for i in ids])
