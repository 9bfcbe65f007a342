"""The Redis repository layer: every key roverpath stores, and the only code that touches Redis.

:class:`Store` (``repository.py``) holds one Redis context (``context.py``: the client, key
layout, TTLs, retry policy, storage ledger and a worker's decode cache, ``cache.py``) and one
repository per resource over it: terrains with their soil maps (``terrains.py``), their
orthoimages (``images.py``), plans with
their planning documents, simulations, samples, trajectories and results (``plans.py``),
operator paths (``operator_paths.py``), running jobs and workers (``jobs.py``),
Idempotency-Keys (``idempotency.py``) and the storage ledger (``quota.py``);
:func:`watch_plan` (``events.py``) follows a plan for the events stream; :class:`RateLimiter`
(``ratelimit.py``) counts requests per key and window. The key layout is documented in
:mod:`.keys`, the value encodings in :mod:`.codec`, the expiry policy in each repository's
module (and all of it in docs/operations.md).
"""

from roverpath.store.events import watch_plan
from roverpath.store.keys import KeyLayout
from roverpath.store.ratelimit import RateDecision, RateLimiter
from roverpath.store.records import PlanRecord, TerrainRecord
from roverpath.store.repository import PUBLIC_OWNER, Store, new_id

__all__ = [
    "PUBLIC_OWNER",
    "KeyLayout",
    "PlanRecord",
    "RateDecision",
    "RateLimiter",
    "Store",
    "TerrainRecord",
    "new_id",
    "watch_plan",
]
