"""How results are stored: gzip'd JSON and np.savez_compressed arrays (no pickles)."""

from __future__ import annotations

import gzip
import hashlib
import io
import json
from collections.abc import Mapping
from typing import Any

import numpy as np


def encode_json(doc: Mapping[str, Any]) -> bytes:
    return gzip.compress(json.dumps(doc, allow_nan=False, separators=(",", ":")).encode(), compresslevel=6)


def decode_json_bytes(blob: bytes) -> bytes:
    return gzip.decompress(blob)


def decode_json(blob: bytes) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(gzip.decompress(blob))
    return doc


def encode_arrays(arrays: Mapping[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    save: Any = np.savez_compressed
    save(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    return buf.getvalue()


def decode_arrays(blob: bytes) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(blob), allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def params_hash(spec: Mapping[str, Any]) -> str:
    """sha256 of the canonical JSON of everything that determines a result."""
    return hashlib.sha256(
        json.dumps(spec, sort_keys=True, separators=(",", ":"), default=str).encode()
    ).hexdigest()
