"""Who is asking: the owner id of the caller's API key, and whether ownership is enforced.

With API keys configured, every terrain and plan records the owner id of the key that made it,
and only that key sees it: any other key gets the same 404 as for an id that never existed, so
ids of other people's records cannot be confirmed by probing. The owner id is a one-way hash of
the key (BLAKE2b with a roverpath personalisation, 128 bits); the key itself is never stored.
Without keys every record belongs to ``public`` and everyone sees everything, as before.
"""

from __future__ import annotations

import hashlib
import hmac
from dataclasses import dataclass

from roverpath.store import PUBLIC_OWNER


def owner_of_key(api_key: str) -> str:
    """The owner id of an API key: 32 hex digits, the same on every API process."""
    return hashlib.blake2b(api_key.encode(), digest_size=16, person=b"roverpath-owner").hexdigest()


@dataclass(frozen=True)
class Access:
    """The caller: ``owner`` is stored with what it makes and names its lists; ``enforced`` is
    False when the service runs without keys (everything shared)."""

    owner: str = PUBLIC_OWNER
    enforced: bool = False

    def can_see(self, record_owner: str) -> bool:
        if not self.enforced:
            return True
        return hmac.compare_digest(record_owner.encode(), self.owner.encode())


SHARED = Access()
