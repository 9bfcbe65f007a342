"""A per-process cache of decoded immutable values: terrains and planning documents.

A terrain's elevations never change once stored, nor does a plan's planning document once saved,
so a worker that decoded one can use the decode again (a whole terrain, or one tile of it under
``{terrain key}#tile:{ti}:{tj}`` when a job read only a window): for each candidate's simulation
and each Monte Carlo chunk instead of unpacking the whole terrain (and planning document) again.
Nothing invalidates an entry, because the values never change; but a value can expire or be
deleted, so the repositories look (one cheap command: the terrain's ``owner`` field, the
planning key's existence and its plan's ``owner``) before they hand out a cached decode, and
answer as if it were not cached when it is gone or its owner is not the one it was decoded for
(:meth:`roverpath.store.terrains.TerrainRepository.load`,
:meth:`roverpath.store.plans.PlanRepository.get_planning`).

The cache belongs to the store it was made with, and a worker's store is made in the process
that uses it, after any fork (:func:`roverpath.jobs.context.get_store`), so no two processes
share one. Entries are keyed by their Redis key (prefix included) and bounded by the bytes they
hold (a terrain's elevations; for a JSON document twice its text's length, an estimate); the
least recently used go first. A value larger than the whole bound is not kept. It is
thread-safe (a lock around each access).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any


@dataclass
class CacheStats:
    hits: int = 0
    misses: int = 0
    evictions: int = 0


@dataclass(frozen=True)
class _Entry:
    value: Any
    owner: str
    nbytes: int


class DecodedCache:
    """An LRU of decoded values, each with the owner it was read for, of at most
    ``max_bytes`` in all."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self.stats = CacheStats()
        self._entries: OrderedDict[str, _Entry] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._entries)

    @property
    def nbytes(self) -> int:
        return self._bytes

    def peek(self, key: str) -> tuple[Any, str] | None:
        """The value under ``key`` and its owner (and it becomes the most recent), or None."""
        with self._lock:
            entry = self._entries.get(key)
            if entry is None:
                self.stats.misses += 1
                return None
            self._entries.move_to_end(key)
            self.stats.hits += 1
            return entry.value, entry.owner

    def put(self, key: str, value: Any, owner: str, nbytes: int) -> None:
        """Keep ``value``, dropping the least recently used entries to stay within the bound."""
        with self._lock:
            self._drop(key)
            if nbytes > self.max_bytes:
                return
            self._entries[key] = _Entry(value, owner, nbytes)
            self._bytes += nbytes
            while self._bytes > self.max_bytes:
                oldest = next(iter(self._entries))
                self._drop(oldest)
                self.stats.evictions += 1

    def discard(self, key: str) -> None:
        """Forget ``key`` (its value expired or was deleted in Redis)."""
        with self._lock:
            self._drop(key)

    def discard_prefix(self, prefix: str) -> None:
        """Forget every key that starts with ``prefix`` (a deleted terrain's tiles)."""
        with self._lock:
            for key in [k for k in self._entries if k.startswith(prefix)]:
                self._drop(key)

    def _drop(self, key: str) -> None:
        entry = self._entries.pop(key, None)
        if entry is not None:
            self._bytes -= entry.nbytes
