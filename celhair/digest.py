"""A digest of arrays and plain values, to tell built or derived parts apart by
their content (the editor keeps Embree scenes and mesh geometry by it)."""

from __future__ import annotations

import hashlib
from collections.abc import Iterable

import numpy as np


def content_digest(values: Iterable[object]) -> bytes:
    """16 bytes that change with any value: arrays by dtype, shape and bytes, the rest by repr."""
    h = hashlib.blake2b(digest_size=16)
    for v in values:
        if isinstance(v, np.ndarray):
            h.update(str((v.dtype, v.shape)).encode())
            h.update(np.ascontiguousarray(v).data)
        else:
            h.update(repr(v).encode())
    return h.digest()
