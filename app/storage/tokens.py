"""Bearer tokens: made at random, stored only as hashes, compared in constant time.

A token carries 256 random bits, so one sha256 (no salt, no stretching) is enough to make the
stored hash useless for logging in, and it lets a presented token be looked up by its hash.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets

TOKEN_BYTES = 32
"""Random bytes in a token (256 bits) [B]."""


def new_token() -> str:
    """A fresh URL-safe token of ``TOKEN_BYTES`` random bytes (43 characters)."""
    return secrets.token_urlsafe(TOKEN_BYTES)


def hash_token(token: str) -> str:
    """sha256 hex digest of the token's UTF-8 bytes (64 characters)."""
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def hashes_match(stored_hash: str | None, token: str) -> bool:
    """Whether ``token`` hashes to ``stored_hash``, compared in constant time."""
    if stored_hash is None or not isinstance(token, str):
        return False
    return hmac.compare_digest(stored_hash.encode("ascii"), hash_token(token).encode("ascii"))
