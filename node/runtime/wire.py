"""The envelope every swarmpose message shares, and the validation pieces its decoders are built from.

Messages are msgpack maps with a schema version ``v`` (README, "Key space and wire format").
Each estimator family owns its messages (``swarmpose.consensus.messages``,
``swarmpose.gauss_newton.messages``, ``swarmpose.gauss_newton.two_level.messages``); this module
holds what they have in common — the size-capped unpacking, the envelope check, the typed
field readers — and the ``status`` reply every agent serves.

Decoding never raises: it returns the decoded message or a :class:`Rejected` with a short
reason (one of :data:`REASONS`), which the receiver counts.  Limits on sizes are enforced by
msgpack itself (``max_*_len``) so a hostile payload cannot make the decoder allocate much.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np

VERSION = 1
# ``meas`` replies and ``status`` maps: bytes and list entries.
MAX_MEAS_BYTES = 1 << 22
MAX_MEAS_ENTRIES = 10000
# Pose lists of the multi-pose messages (9 floats a 3-D rotation).
MAX_POSES = 100000
FLOAT64 = np.dtype("<f8")
_PLAIN_NUMBERS = frozenset({float, int})


@dataclass(frozen=True)
class Rejected:
    """Why a payload was dropped; ``reason`` is one of the counter names in :data:`REASONS`."""

    reason: str


REASONS = ("oversize", "msgpack", "schema", "version", "type", "shape", "nonfinite", "id_mismatch", "replay")


def unpack(payload: bytes, max_array: int, max_bin: int = 0) -> Any:
    """msgpack with every container and string length capped (the caller caps the bytes)."""
    return msgpack.unpackb(
        payload,
        raw=False,
        strict_map_key=True,
        max_str_len=256,
        max_bin_len=max_bin,
        max_array_len=max_array,
        max_map_len=32,
        max_ext_len=0,
    )


def is_int(value: Any) -> bool:
    """An integer that is not a bool."""
    return isinstance(value, int) and not isinstance(value, bool)


def floats(value: Any, length: int) -> np.ndarray | Rejected:
    """A list of ``length`` finite numbers (not bools) as float64.

    Checked on the Python list (no numpy call on the accepting path of the common case, which
    is the receive hot path): exact ``float``/``int`` entries are numbers, and a finite sum
    means every entry is finite (any infinity or NaN makes the sum non-finite); otherwise the
    entries are checked one by one, with the same outcome."""
    if not isinstance(value, list):
        return Rejected("type")
    if len(value) != length:
        return Rejected("shape")
    if not set(map(type, value)) <= _PLAIN_NUMBERS and not all(
            isinstance(v, (float, int)) and not isinstance(v, bool) for v in value):
        return Rejected("type")
    arr = np.array(value, dtype=np.float64)
    if not math.isfinite(sum(value)) and not np.all(np.isfinite(arr)):
        return Rejected("nonfinite")
    return arr


def check_stamp(value: Any) -> Rejected | None:
    """The sender's clock must be a finite number (not a bool)."""
    if not isinstance(value, (float, int)) or isinstance(value, bool):
        return Rejected("type")
    if not math.isfinite(value):
        return Rejected("nonfinite")
    return None


def envelope(payload: bytes, key_id: int, limit: int, keys: set[str], max_array: int = 9 * MAX_POSES,
             max_bin: int = 0) -> dict[str, Any] | Rejected:
    """Size, msgpack, map, schema version, required keys, integer ``id`` matching the key."""
    if len(payload) > limit:
        return Rejected("oversize")
    try:
        msg = unpack(payload, max_array, max_bin)
    except Exception:  # msgpack raises many types (ExtraData, ValueError, FormatError, ...)
        return Rejected("msgpack")
    if not isinstance(msg, dict):
        return Rejected("schema")
    if msg.get("v") != VERSION:
        return Rejected("version" if "v" in msg else "schema")
    if not keys <= msg.keys():
        return Rejected("schema")
    if not is_int(msg["id"]):
        return Rejected("type")
    if msg["id"] != key_id:
        return Rejected("id_mismatch")
    return msg


def ids(value: Any) -> np.ndarray | Rejected:
    """A list of non-negative integers (pose or agent ids)."""
    if not isinstance(value, list) or not all(is_int(v) and v >= 0 for v in value):
        return Rejected("type")
    return np.array(value, dtype=np.int64)


def rotation(value: Any, d: int) -> np.ndarray | Rejected:
    """A d×d rotation sent as d² floats, row-major."""
    R = floats(value, d * d)
    if isinstance(R, Rejected):
        return R
    R = R.reshape(d, d)
    if np.abs(R).max() > 1.0 + 1e-6:  # entries of a rotation are in [-1, 1]; also keeps R·Rᵀ finite
        return Rejected("shape")
    if np.abs(R.T @ R - np.eye(d)).max() > 1e-6 or abs(np.linalg.det(R) - 1.0) > 1e-6:
        return Rejected("shape")
    return R


def relative_pose(entry: dict[str, Any], d: int) -> tuple[np.ndarray, np.ndarray] | Rejected:
    """The ``t`` (d floats) and ``R`` (a d×d rotation, row-major) of one measurement entry."""
    t = floats(entry["t"], d)
    if isinstance(t, Rejected):
        return t
    R = rotation(entry["R"], d)
    return R if isinstance(R, Rejected) else (t, R)


def float_bytes(values: np.ndarray) -> bytes:
    """float64 values as little-endian bytes (what msgpack carries as ``bin``)."""
    return np.ascontiguousarray(values, dtype=FLOAT64).tobytes()


def float_array(value: Any, length: int | None) -> np.ndarray | Rejected:
    """float64 values from msgpack bytes: the right length and all finite."""
    if not isinstance(value, bytes):
        return Rejected("type")
    if len(value) % FLOAT64.itemsize or (length is not None and len(value) != length * FLOAT64.itemsize):
        return Rejected("shape")
    arr = np.frombuffer(value, dtype=FLOAT64).astype(np.float64)
    if not np.all(np.isfinite(arr)):
        return Rejected("nonfinite")
    return arr


def encode_status(status: dict[str, Any]) -> bytes:
    """Pack a status map (adds the schema version)."""
    return msgpack.packb({"v": VERSION, **status})


def decode_status(payload: bytes, key_id: int) -> dict[str, Any] | Rejected:
    """Decode a status reply; only its envelope (``v``, ``id``) is validated."""
    if len(payload) > MAX_MEAS_BYTES:
        return Rejected("oversize")
    try:
        msg = unpack(payload, MAX_MEAS_ENTRIES)
    except Exception:
        return Rejected("msgpack")
    if not isinstance(msg, dict) or msg.get("v") != VERSION or msg.get("id") != key_id:
        return Rejected("schema")
    return msg
