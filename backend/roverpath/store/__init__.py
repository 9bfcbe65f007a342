"""The Redis repository layer: every key roverpath stores, and the only code that touches Redis.

:class:`Store` (``repository.py``) owns terrains (compressed arrays), plan records, planning
results, simulations, trajectories and worker heartbeats; :func:`watch_plan` (``events.py``)
follows a plan for the events stream; :class:`RateLimiter` (``ratelimit.py``) counts requests
per key and window. The key layout is documented in :mod:`.keys`, the value
encodings in :mod:`.codec`, the expiry policy in :mod:`.repository` (and all of it in
docs/operations.md).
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
