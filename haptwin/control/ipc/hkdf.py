"""HKDF with HMAC-SHA256 (RFC 5869): the network link's per-session keys.

The lab's link key never signs a record itself: each session of the link signs with
a key derived from it and both sides' fresh nonces (``control.ipc.link_session``).

.. math::

    PRK = \\mathrm{HMAC}(salt, IKM), \\qquad
    T(i) = \\mathrm{HMAC}(PRK, T(i-1) \\,\\|\\, info \\,\\|\\, i), \\qquad
    OKM = T(1) \\,\\|\\, T(2) \\,\\|\\, \\dots \\text{ cut to } L \\text{ bytes}

(RFC 5869 §2.2 extract and §2.3 expand; an empty salt is ``HashLen`` zero bytes.)
"""

from __future__ import annotations

import hashlib
import hmac

from haptwin.errors import ConfigError

HASH_BYTES = hashlib.sha256().digest_size


def extract(salt: bytes, ikm: bytes) -> bytes:
    """The pseudorandom key PRK [``HASH_BYTES`` bytes] of ``ikm`` under ``salt``."""
    return hmac.digest(salt or bytes(HASH_BYTES), ikm, hashlib.sha256)


def expand(prk: bytes, info: bytes, length: int) -> bytes:
    """``length`` bytes of output keying material from ``prk`` for ``info``."""
    if not 0 < length <= 255 * HASH_BYTES:
        raise ConfigError("hkdf.length", f"must be in [1, {255 * HASH_BYTES}], got {length}")
    out, block = b"", b""
    for i in range(1, -(-length // HASH_BYTES) + 1):
        block = hmac.digest(prk, block + info + bytes([i]), hashlib.sha256)
        out += block
    return out[:length]


def hkdf(ikm: bytes, salt: bytes, info: bytes, length: int = HASH_BYTES) -> bytes:
    """HKDF-SHA256: ``expand(extract(salt, ikm), info, length)``."""
    return expand(extract(salt, ikm), info, length)
