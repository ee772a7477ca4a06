"""Messages of the consensus estimator (README, "Key space and wire format").

* ``swarmpose/<ns>/agent/<id>/state`` — published every iteration::

      {"v": 1, "id": int, "inc": int, "k": int, "t": [d floats], "x": [r floats], "stamp": float}

  ``inc`` is the sender's incarnation (random per process start), ``k`` its iteration,
  ``stamp`` its wall clock (s).  About 95 bytes in 3-D.
* ``swarmpose/<ns>/agent/<id>/meas`` — queryable, the agent's raw measurements::

      {"v": 1, "id": int, "dimension": d, "estimator": str, "mode": str, "law": str,
       "consistency": str, "meas": [{"to": int, "t": [d floats], "R": [d*d floats, row-major]}, ...],
       "known_R": [d*d floats] | null}

  ``known_R`` is the agent's true rotation, sent only in ``translation`` mode (the paper's
  case 1, where rotations are known), so neighbours and the observer can use it.  An agent
  run with ``--robust pairwise`` adds ``"robust": [σ_t m, σ_r rad, threshold]`` (three positive
  finite floats), the test it applies (:mod:`.robust`), so its neighbours can check they apply
  the same one and the observer can name the dropped edges; without it the key is absent.
"""

from __future__ import annotations

from dataclasses import dataclass

import msgpack
import numpy as np

from swarmpose.consensus.robust import PairwiseTest
from swarmpose.geometry.rotation import rotation_dim
from swarmpose.runtime.wire import (
    MAX_MEAS_BYTES,
    MAX_MEAS_ENTRIES,
    VERSION,
    Rejected,
    check_stamp,
    envelope,
    floats,
    is_int,
    relative_pose,
    rotation,
    unpack,
)

MAX_STATE_BYTES = 4096
_STATE_KEYS = frozenset({"id", "inc", "k", "t", "x", "stamp"})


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
    robust: PairwiseTest | None = None


def encode_state(agent: int, inc: int, k: int, t: np.ndarray, x: np.ndarray, stamp: float) -> bytes:
    """Pack a state message."""
    return msgpack.packb(
        {"v": VERSION, "id": agent, "inc": inc, "k": k, "t": [float(v) for v in t], "x": [float(v) for v in x],
         "stamp": float(stamp)}
    )


def decode_state(payload: bytes, key_id: int, dimension: int = 3) -> State | Rejected:
    """Validate and decode a state message received on ``agent/<key_id>/state``.

    Its checks run in their own order (types before the id), which the rejection counters
    of a live team are read against; the multi-pose messages use :func:`envelope`."""
    if len(payload) > MAX_STATE_BYTES:
        return Rejected("oversize")
    try:
        msg = unpack(payload, 16)
    except Exception:  # msgpack raises many types (ExtraData, ValueError, FormatError, ...)
        return Rejected("msgpack")
    if not isinstance(msg, dict):
        return Rejected("schema")
    if msg.get("v") != VERSION:
        return Rejected("version" if "v" in msg else "schema")
    if not _STATE_KEYS <= msg.keys():
        return Rejected("schema")
    if not (is_int(msg["id"]) and is_int(msg["inc"]) and is_int(msg["k"])):
        return Rejected("type")
    stamp = check_stamp(msg["stamp"])
    if stamp is not None:
        return stamp
    if msg["id"] != key_id:
        return Rejected("id_mismatch")
    if msg["k"] < 0:
        return Rejected("type")
    t = floats(msg["t"], dimension)
    if isinstance(t, Rejected):
        return t
    x = floats(msg["x"], rotation_dim(dimension))
    if isinstance(x, Rejected):
        return x
    return State(id=msg["id"], inc=msg["inc"], k=msg["k"], t=t, x=x, stamp=float(msg["stamp"]))


def encode_measurements(
    agent: int, dimension: int, to: np.ndarray, t: np.ndarray, R: np.ndarray, *, estimator: str, mode: str, law: str,
    consistency: str, known_R: np.ndarray | None = None, robust: PairwiseTest | None = None,
) -> bytes:
    """Pack an agent's raw measurements (one entry per measurement, repeats allowed) and its settings."""
    meas = [{"to": int(to[k]), "t": [float(v) for v in t[k]], "R": [float(v) for v in R[k].ravel()]}
            for k in range(len(to))]
    msg = {
        "v": VERSION, "id": agent, "dimension": dimension, "estimator": estimator, "mode": mode, "law": law,
        "consistency": consistency, "meas": meas,
        "known_R": None if known_R is None else [float(v) for v in np.asarray(known_R).ravel()],
    }
    if robust is not None:
        msg["robust"] = [float(robust.sigma_t), float(robust.sigma_r), float(robust.threshold)]
    return msgpack.packb(msg)


def _robust(value: object) -> PairwiseTest | Rejected:
    """The announced pairwise test: three positive finite floats."""
    numbers = floats(value, 3)
    if isinstance(numbers, Rejected):
        return numbers
    if not bool(np.all(numbers > 0)):
        return Rejected("type")
    return PairwiseTest(float(numbers[0]), float(numbers[1]), float(numbers[2]))


def decode_measurements(payload: bytes, key_id: int) -> MeasurementSet | Rejected:
    """Validate and decode a ``meas`` reply received from ``agent/<key_id>/meas``."""
    settings = ("estimator", "mode", "law", "consistency")
    msg = envelope(payload, key_id, MAX_MEAS_BYTES, {"id", "dimension", "meas", "known_R", *settings}, MAX_MEAS_ENTRIES)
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
        if not isinstance(e, dict) or not {"to", "t", "R"} <= e.keys() or not is_int(e["to"]) or e["to"] < 0:
            return Rejected("schema")
        relative = relative_pose(e, d)
        if isinstance(relative, Rejected):
            return relative
        to[k], (t[k], R[k]) = e["to"], relative
    if np.any(to == key_id):
        return Rejected("schema")
    known: np.ndarray | None = None
    if msg["known_R"] is not None:
        decoded = rotation(msg["known_R"], d)
        if isinstance(decoded, Rejected):
            return decoded
        known = decoded
    robust: PairwiseTest | None = None
    if "robust" in msg:
        test = _robust(msg["robust"])
        if isinstance(test, Rejected):
            return test
        robust = test
    return MeasurementSet(id=msg["id"], dimension=d, estimator=msg["estimator"], mode=msg["mode"], law=msg["law"],
                          consistency=msg["consistency"], to=to, t=t, R=R, known_R=known, robust=robust)
