"""Wire format of swarmpose messages: msgpack maps with a schema version ``v``.

Keys (see README, "Wire format"):

* ``swarmpose/<ns>/agent/<id>/state`` — published every iteration::

      {"v": 1, "id": int, "inc": int, "k": int, "t": [d floats], "x": [r floats], "stamp": float}

  ``inc`` is the sender's incarnation (random per process start), ``k`` its iteration,
  ``stamp`` its wall clock (s).  About 99 bytes in 3-D.
* ``swarmpose/<ns>/agent/<id>/meas`` — queryable, the agent's raw measurements::

      {"v": 1, "id": int, "dimension": d, "estimator": str, "mode": str, "law": str,
       "consistency": str, "meas": [{"to": int, "t": [d floats], "R": [d*d floats, row-major]}, ...],
       "known_R": [d*d floats] | null}

  ``known_R`` is the agent's true rotation, sent only in ``translation`` mode (the paper's
  case 1, where rotations are known), so neighbours and the observer can use it.

* ``swarmpose/<ns>/agent/<id>/status`` — queryable, iteration/rate/counters (free-form map
  with ``v`` and ``id``; only read by operator tools).

Decoding never raises: it returns the decoded message or a :class:`Rejected` with a short
reason, which the receiver counts.  Limits on sizes are enforced by msgpack itself
(``max_*_len``) so a hostile payload cannot make the decoder allocate much.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np

from swarmpose.gauss_newton.two_level.stages import DONE, EXCHANGE, GATHER, StagePayload

VERSION = 1
MAX_STATE_BYTES = 4096
MAX_MEAS_BYTES = 1 << 22
MAX_MEAS_ENTRIES = 10000


@dataclass(frozen=True)
class Rejected:
    """Why a payload was dropped; ``reason`` is one of the counter names in :data:`REASONS`."""

    reason: str


REASONS = ("oversize", "msgpack", "schema", "version", "type", "shape", "nonfinite", "id_mismatch", "replay")


@dataclass(frozen=True)
class State:
    """A neighbour's published estimate."""

    id: int
    inc: int
    k: int
    t: np.ndarray
    x: np.ndarray
    stamp: float


@dataclass(frozen=True)
class MeasurementSet:
    """An agent's raw measurements of its neighbours, as served by its ``meas`` queryable."""

    id: int
    dimension: int
    estimator: str
    mode: str
    law: str
    consistency: str
    to: np.ndarray
    t: np.ndarray
    R: np.ndarray
    known_R: np.ndarray | None = None


def _unpack(payload: bytes, max_array: int, max_bin: int = 0) -> Any:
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


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _floats(value: Any, length: int) -> np.ndarray | Rejected:
    if not isinstance(value, list):
        return Rejected("type")
    if len(value) != length:
        return Rejected("shape")
    if not all(isinstance(v, (float, int)) and not isinstance(v, bool) for v in value):
        return Rejected("type")
    arr = np.array(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        return Rejected("nonfinite")
    return arr


def _stamp(value: Any) -> Rejected | None:
    """The sender's clock must be a finite number (not a bool)."""
    if not isinstance(value, (float, int)) or isinstance(value, bool):
        return Rejected("type")
    if not math.isfinite(value):
        return Rejected("nonfinite")
    return None


def encode_state(agent: int, inc: int, k: int, t: np.ndarray, x: np.ndarray, stamp: float) -> bytes:
    """Pack a state message."""
    return msgpack.packb(
        {"v": VERSION, "id": agent, "inc": inc, "k": k, "t": [float(v) for v in t], "x": [float(v) for v in x],
         "stamp": float(stamp)}
    )


def decode_state(payload: bytes, key_id: int, dimension: int = 3) -> State | Rejected:
    """Validate and decode a state message received on ``agent/<key_id>/state``."""
    if len(payload) > MAX_STATE_BYTES:
        return Rejected("oversize")
    try:
        msg = _unpack(payload, 16)
    except Exception:  # msgpack raises many types (ExtraData, ValueError, FormatError, ...)
        return Rejected("msgpack")
    if not isinstance(msg, dict):
        return Rejected("schema")
    if msg.get("v") != VERSION:
        return Rejected("version" if "v" in msg else "schema")
    if not {"id", "inc", "k", "t", "x", "stamp"} <= msg.keys():
        return Rejected("schema")
    if not (_is_int(msg["id"]) and _is_int(msg["inc"]) and _is_int(msg["k"])):
        return Rejected("type")
    stamp = _stamp(msg["stamp"])
    if stamp is not None:
        return stamp
    if msg["id"] != key_id:
        return Rejected("id_mismatch")
    if msg["k"] < 0:
        return Rejected("type")
    t = _floats(msg["t"], dimension)
    if isinstance(t, Rejected):
        return t
    x = _floats(msg["x"], 3 if dimension == 3 else 1)
    if isinstance(x, Rejected):
        return x
    return State(id=msg["id"], inc=msg["inc"], k=msg["k"], t=t, x=x, stamp=float(msg["stamp"]))


def encode_measurements(
    agent: int, dimension: int, to: np.ndarray, t: np.ndarray, R: np.ndarray, *, estimator: str, mode: str, law: str,
    consistency: str, known_R: np.ndarray | None = None,
) -> bytes:
    """Pack an agent's raw measurements (one entry per measurement, repeats allowed) and its settings."""
    meas = [{"to": int(to[k]), "t": [float(v) for v in t[k]], "R": [float(v) for v in R[k].ravel()]} for k in range(len(to))]
    return msgpack.packb({
        "v": VERSION, "id": agent, "dimension": dimension, "estimator": estimator, "mode": mode, "law": law,
        "consistency": consistency, "meas": meas,
        "known_R": None if known_R is None else [float(v) for v in np.asarray(known_R).ravel()],
    })


def _rotation(value: Any, d: int) -> np.ndarray | Rejected:
    R = _floats(value, d * d)
    if isinstance(R, Rejected):
        return R
    R = R.reshape(d, d)
    if np.abs(R).max() > 1.0 + 1e-6:  # entries of a rotation are in [-1, 1]; also keeps R·Rᵀ finite
        return Rejected("shape")
    if np.abs(R.T @ R - np.eye(d)).max() > 1e-6 or abs(np.linalg.det(R) - 1.0) > 1e-6:
        return Rejected("shape")
    return R


def _relative_pose(entry: dict, d: int) -> tuple[np.ndarray, np.ndarray] | Rejected:
    """The ``t`` (d floats) and ``R`` (a d×d rotation, row-major) of one measurement entry."""
    t = _floats(entry["t"], d)
    if isinstance(t, Rejected):
        return t
    R = _rotation(entry["R"], d)
    return R if isinstance(R, Rejected) else (t, R)


def decode_measurements(payload: bytes, key_id: int) -> MeasurementSet | Rejected:
    """Validate and decode a ``meas`` reply received from ``agent/<key_id>/meas``."""
    settings = ("estimator", "mode", "law", "consistency")
    msg = _envelope(payload, key_id, MAX_MEAS_BYTES, {"id", "dimension", "meas", "known_R", *settings}, MAX_MEAS_ENTRIES)
    if isinstance(msg, Rejected):
        return msg
    if msg["dimension"] not in (2, 3) or not all(isinstance(msg[k], str) for k in settings):
        return Rejected("type")
    d = msg["dimension"]
    entries = msg["meas"]
    if not isinstance(entries, list) or not entries:
        return Rejected("schema")
    to = np.zeros(len(entries), dtype=np.int64)
    t = np.zeros((len(entries), d))
    R = np.zeros((len(entries), d, d))
    for k, e in enumerate(entries):
        if not isinstance(e, dict) or not {"to", "t", "R"} <= e.keys() or not _is_int(e["to"]) or e["to"] < 0:
            return Rejected("schema")
        relative = _relative_pose(e, d)
        if isinstance(relative, Rejected):
            return relative
        to[k], (t[k], R[k]) = e["to"], relative
    if np.any(to == key_id):
        return Rejected("schema")
    known = None
    if msg["known_R"] is not None:
        known = _rotation(msg["known_R"], d)
        if isinstance(known, Rejected):
            return known
    return MeasurementSet(id=msg["id"], dimension=d, estimator=msg["estimator"], mode=msg["mode"], law=msg["law"],
                          consistency=msg["consistency"], to=to, t=t, R=R, known_R=known)


def encode_status(status: dict[str, Any]) -> bytes:
    """Pack a status map (adds the schema version)."""
    return msgpack.packb({"v": VERSION, **status})


def decode_status(payload: bytes, key_id: int) -> dict[str, Any] | Rejected:
    """Decode a status reply; only its envelope (``v``, ``id``) is validated."""
    if len(payload) > MAX_MEAS_BYTES:
        return Rejected("oversize")
    try:
        msg = _unpack(payload, MAX_MEAS_ENTRIES)
    except Exception:
        return Rejected("msgpack")
    if not isinstance(msg, dict) or msg.get("v") != VERSION or msg.get("id") != key_id:
        return Rejected("schema")
    return msg


# -- gauss-newton estimator: multi-pose states and pose-graph measurements -------------------
#
# state:    {"v": 1, "id", "inc", "k", "stamp", "phase": str, "settled": bool,
#            "ids": [pose ids], "t": [3·s floats], "R": [9·s floats]}
#           (R holds the relaxed 3×3 blocks in the "rotation" phase of the chordal start)
# meas:     {"v": 1, "id", "dimension", "estimator": "gauss-newton", "owned": [pose ids],
#            "neighbours": [agent ids], "meas": [{"i", "j", "t", "R", "kappa", "tau"}, ...]}
#           (the measurements whose first pose the agent owns, each counted once in the team)
# estimate: a state message with every owned pose (served by the ``estimate`` queryable)

MAX_POSE_STATE_BYTES = 1 << 22
MAX_POSES = 100000
# Relaxed chordal blocks are not rotations, but a sane one has entries of order 1.
MAX_BLOCK_ENTRY = 1e3


@dataclass(frozen=True)
class PoseState:
    """A multi-pose state message of the ``gauss-newton`` estimator."""

    id: int
    inc: int
    k: int
    stamp: float
    phase: str
    settled: bool
    ids: np.ndarray
    t: np.ndarray
    R: np.ndarray


@dataclass(frozen=True)
class PoseMeasurementSet:
    """What a ``gauss-newton`` agent serves on ``meas``: its poses and its measurements."""

    id: int
    dimension: int
    estimator: str
    owned: np.ndarray
    to: np.ndarray  # neighbour agents (the observer waits for all of them)
    i: np.ndarray
    j: np.ndarray
    t: np.ndarray
    R: np.ndarray
    kappa: np.ndarray
    tau: np.ndarray


def encode_pose_state(agent: int, inc: int, k: int, stamp: float, phase: str, settled: bool, ids: np.ndarray,
                      t: np.ndarray, R: np.ndarray) -> bytes:
    """Pack a multi-pose state (float64 lists; about 110 bytes a pose in 3-D)."""
    return msgpack.packb({
        "v": VERSION, "id": agent, "inc": inc, "k": k, "stamp": float(stamp), "phase": phase, "settled": bool(settled),
        "ids": [int(v) for v in ids], "t": np.asarray(t, dtype=np.float64).ravel().tolist(),
        "R": np.asarray(R, dtype=np.float64).ravel().tolist(),
    })


def _envelope(payload: bytes, key_id: int, limit: int, keys: set[str], max_array: int = 9 * MAX_POSES,
              max_bin: int = 0) -> dict | Rejected:
    """Size, msgpack, map, schema version, required keys, integer ``id`` matching the key."""
    if len(payload) > limit:
        return Rejected("oversize")
    try:
        msg = _unpack(payload, max_array, max_bin)
    except Exception:
        return Rejected("msgpack")
    if not isinstance(msg, dict):
        return Rejected("schema")
    if msg.get("v") != VERSION:
        return Rejected("version" if "v" in msg else "schema")
    if not keys <= msg.keys():
        return Rejected("schema")
    if not _is_int(msg["id"]):
        return Rejected("type")
    if msg["id"] != key_id:
        return Rejected("id_mismatch")
    return msg


def _ids(value: Any) -> np.ndarray | Rejected:
    if not isinstance(value, list) or not all(_is_int(v) and v >= 0 for v in value):
        return Rejected("type")
    return np.array(value, dtype=np.int64)


def decode_pose_state(payload: bytes, key_id: int, dimension: int = 3) -> PoseState | Rejected:
    """Validate and decode a multi-pose state received on ``agent/<key_id>/state`` (or ``estimate``)."""
    msg = _envelope(payload, key_id, MAX_POSE_STATE_BYTES, {"id", "inc", "k", "stamp", "phase", "settled", "ids", "t", "R"})
    if isinstance(msg, Rejected):
        return msg
    if not (_is_int(msg["inc"]) and _is_int(msg["k"]) and msg["k"] >= 0 and isinstance(msg["phase"], str)
            and isinstance(msg["settled"], bool)):
        return Rejected("type")
    stamp = _stamp(msg["stamp"])
    if stamp is not None:
        return stamp
    ids = _ids(msg["ids"])
    if isinstance(ids, Rejected):
        return ids
    s = len(ids)
    t = _floats(msg["t"], s * dimension)
    if isinstance(t, Rejected):
        return t
    R = _floats(msg["R"], s * dimension * dimension)
    if isinstance(R, Rejected):
        return R
    if s and np.abs(R).max() > MAX_BLOCK_ENTRY:
        return Rejected("shape")
    return PoseState(id=msg["id"], inc=msg["inc"], k=msg["k"], stamp=float(msg["stamp"]), phase=msg["phase"],
                     settled=msg["settled"], ids=ids, t=t.reshape(s, dimension), R=R.reshape(s, dimension, dimension))


def encode_pose_measurements(agent: int, dimension: int, owned: np.ndarray, neighbours: list[int], i: np.ndarray,
                             j: np.ndarray, t: np.ndarray, R: np.ndarray, kappa: np.ndarray, tau: np.ndarray) -> bytes:
    """Pack a ``gauss-newton`` agent's poses and measurements."""
    meas = [{"i": int(i[k]), "j": int(j[k]), "t": [float(v) for v in t[k]], "R": [float(v) for v in R[k].ravel()],
             "kappa": float(kappa[k]), "tau": float(tau[k])} for k in range(len(i))]
    return msgpack.packb({"v": VERSION, "id": agent, "dimension": dimension, "estimator": "gauss-newton",
                          "owned": [int(v) for v in owned], "neighbours": [int(a) for a in neighbours], "meas": meas})


def decode_pose_measurements(payload: bytes, key_id: int) -> PoseMeasurementSet | Rejected:
    """Validate and decode a ``gauss-newton`` agent's ``meas`` reply."""
    msg = _envelope(payload, key_id, MAX_MEAS_BYTES, {"id", "dimension", "estimator", "owned", "neighbours", "meas"})
    if isinstance(msg, Rejected):
        return msg
    d = msg["dimension"]
    if d not in (2, 3) or msg["estimator"] != "gauss-newton":
        return Rejected("type")
    owned, nbrs = _ids(msg["owned"]), _ids(msg["neighbours"])
    if isinstance(owned, Rejected) or isinstance(nbrs, Rejected):
        return Rejected("type")
    entries = msg["meas"]
    if not isinstance(entries, list):
        return Rejected("schema")
    m = len(entries)
    i, j = np.zeros(m, dtype=np.int64), np.zeros(m, dtype=np.int64)
    t, R, kappa, tau = np.zeros((m, d)), np.zeros((m, d, d)), np.zeros(m), np.zeros(m)
    for k, e in enumerate(entries):
        if not isinstance(e, dict) or not {"i", "j", "t", "R", "kappa", "tau"} <= e.keys():
            return Rejected("schema")
        if not (_is_int(e["i"]) and _is_int(e["j"]) and e["i"] >= 0 and e["j"] >= 0 and e["i"] != e["j"]):
            return Rejected("type")
        relative = _relative_pose(e, d)
        if isinstance(relative, Rejected):
            return relative
        w = _floats([e["kappa"], e["tau"]], 2)
        if isinstance(w, Rejected):
            return w
        if np.any(w <= 0):
            return Rejected("shape")
        i[k], j[k], (t[k], R[k]), (kappa[k], tau[k]) = e["i"], e["j"], relative, w
    return PoseMeasurementSet(id=msg["id"], dimension=d, estimator="gauss-newton", owned=owned, to=nbrs, i=i, j=j,
                              t=t, R=R, kappa=kappa, tau=tau)


def decode_any_measurements(payload: bytes, key_id: int) -> MeasurementSet | PoseMeasurementSet | Rejected:
    """A ``meas`` reply of either estimator (told apart by its ``estimator`` field)."""
    first = decode_measurements(payload, key_id)
    if not isinstance(first, Rejected):
        return first
    second = decode_pose_measurements(payload, key_id)
    return first if isinstance(second, Rejected) else second


# -- two-level method (swarmpose.gauss_newton.two_level.agent): stage messages on the same ``state`` key --------
# state:    {"v": 1, "id", "inc", "k", "stamp", "stage": int, "cur": P, "prev": P | null}
#           P = {"kind": "exchange", "ids": [pose ids], "width": w, "rows": bin(w·len(ids) float64)}
#             | {"kind": "gather", "known": [[agent id, bin(float64)], ...], "have": [agent ids]}
#             | {"kind": "done"}
#           ("known": the contributions some neighbour still lacks; "have": all the sender holds)
#           (float arrays as little-endian float64 bytes: a Gauss–Newton exchange carries 6 floats
#           a separator pose every CG iteration, and decoding lists of floats dominated the agents'
#           time — 30 % of it on parking-garage in 16 agents)

MAX_STAGE_BYTES = 1 << 26
MAX_STAGE_ENTRIES = 1 << 20
MAX_STAGE_WIDTH = 4096
FLOAT64 = np.dtype("<f8")


def _float_bytes(values: np.ndarray) -> bytes:
    return np.ascontiguousarray(values, dtype=FLOAT64).tobytes()


def _float_array(value: Any, length: int | None) -> np.ndarray | Rejected:
    """float64 values from msgpack bytes: the right length and all finite."""
    if not isinstance(value, bytes):
        return Rejected("type")
    if len(value) % FLOAT64.itemsize or (length is not None and len(value) != length * FLOAT64.itemsize):
        return Rejected("shape")
    arr = np.frombuffer(value, dtype=FLOAT64).astype(np.float64)
    if not np.all(np.isfinite(arr)):
        return Rejected("nonfinite")
    return arr


@dataclass(frozen=True)
class StageState:
    """A decoded stage message of the ``two-level`` method (``swarmpose.gauss_newton.two_level.stages.StageMessage`` + transport)."""

    id: int
    inc: int
    k: int
    stamp: float
    stage: int
    current: StagePayload
    previous: StagePayload | None


def _pack_stage_payload(payload: StagePayload | None) -> dict | None:
    if payload is None:
        return None
    if payload.kind == "exchange":
        rows = np.asarray(payload.rows, dtype=np.float64)
        return {"kind": "exchange", "ids": [int(v) for v in payload.ids], "width": int(rows.shape[1]),
                "rows": _float_bytes(rows)}
    if payload.kind == "gather":
        return {"kind": "gather", "known": [[int(a), _float_bytes(v)] for a, v in payload.known.items()],
                "have": [int(a) for a in (payload.have if payload.have is not None else payload.known)]}
    return {"kind": payload.kind}


def encode_stage_state(agent: int, inc: int, k: int, stamp: float, stage: int, current: StagePayload,
                       previous: StagePayload | None) -> bytes:
    """Pack a stage message (float64 lists)."""
    return msgpack.packb({"v": VERSION, "id": agent, "inc": inc, "k": k, "stamp": float(stamp), "stage": int(stage),
                          "cur": _pack_stage_payload(current), "prev": _pack_stage_payload(previous)})


def _stage_payload(value: Any) -> StagePayload | Rejected:
    if not isinstance(value, dict) or value.get("kind") not in (EXCHANGE, GATHER, DONE):
        return Rejected("schema")
    if value["kind"] == DONE:
        return StagePayload(DONE)
    if value["kind"] == EXCHANGE:
        if not {"ids", "width", "rows"} <= value.keys():
            return Rejected("schema")
        ids = _ids(value["ids"])
        width = value["width"]
        if isinstance(ids, Rejected) or not _is_int(width) or not 0 <= width <= MAX_STAGE_WIDTH:
            return Rejected("type")
        rows = _float_array(value["rows"], ids.size * width)
        if isinstance(rows, Rejected):
            return rows
        return StagePayload(EXCHANGE, ids=ids, rows=rows.reshape(ids.size, width))
    known, have = value.get("known"), value.get("have")
    if not isinstance(known, list) or not isinstance(have, list):
        return Rejected("schema")
    holders = _ids(have)
    if isinstance(holders, Rejected):
        return holders
    out: dict[int, np.ndarray] = {}
    for entry in known:
        if not (isinstance(entry, list) and len(entry) == 2 and _is_int(entry[0]) and entry[0] >= 0):
            return Rejected("type")
        values = _float_array(entry[1], None)
        if isinstance(values, Rejected):
            return values
        out[entry[0]] = values
    return StagePayload(GATHER, known=out, have=tuple(int(a) for a in holders))


def decode_stage_state(payload: bytes, key_id: int) -> StageState | Rejected:
    """Validate and decode a stage message received on ``agent/<key_id>/state``."""
    msg = _envelope(payload, key_id, MAX_STAGE_BYTES, {"id", "inc", "k", "stamp", "stage", "cur", "prev"},
                    max_array=MAX_STAGE_ENTRIES, max_bin=MAX_STAGE_BYTES)
    if isinstance(msg, Rejected):
        return msg
    if not (_is_int(msg["inc"]) and _is_int(msg["k"]) and msg["k"] >= 0 and _is_int(msg["stage"]) and msg["stage"] >= 0):
        return Rejected("type")
    stamp = _stamp(msg["stamp"])
    if stamp is not None:
        return stamp
    current = _stage_payload(msg["cur"])
    if isinstance(current, Rejected):
        return current
    previous = None if msg["prev"] is None else _stage_payload(msg["prev"])
    if isinstance(previous, Rejected):
        return previous
    return StageState(id=msg["id"], inc=msg["inc"], k=msg["k"], stamp=float(msg["stamp"]), stage=msg["stage"],
                      current=current, previous=previous)
