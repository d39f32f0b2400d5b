"""Content identities: canonical JSON, the parameters' hash and a file's SHA-256."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "canonical_json",
    "json_default",
    "params_hash",
    "digest",
]


def canonical_json(obj: Any) -> str:
    """Compact JSON with sorted keys, ASCII only (fixed-length ASCII attributes for MATLAB)."""
    return json.dumps(
        obj, sort_keys=True, ensure_ascii=True, separators=(",", ":"), default=json_default
    )


def json_default(o: Any) -> Any:
    """numpy values as plain JSON values, paths as text (``json.dumps(default=...)``)."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


def params_hash(params: Any) -> str:
    """Short content hash of JSON-able parameters (first 16 hex digits of SHA-256)."""
    return hashlib.sha256(canonical_json(params).encode()).hexdigest()[:16]


def digest(path: Path) -> str:
    """SHA-256 of a file's bytes (artefacts are reproducible, so this is a content id)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
