"""Stage messages of the ``two-level`` method, on the agent's ``state`` key.

::

    state:  {"v": 1, "id", "inc", "k", "stamp", "stage": int, "cur": P, "prev": P | null}
            P = {"kind": "exchange", "ids": [pose ids], "width": w, "rows": bin(w·len(ids) values)
                 [, "dtype": "f4"]}
              | {"kind": "exchange"}            (the sender's rows of this stage went out before)
              | {"kind": "gather", "known": [[agent id, bin(float64)], ...], "have": [agent ids]}
              | {"kind": "done"}
            ("known": the contributions the sender has not sent yet and some neighbour may lack —
             at the heartbeat all those some neighbour may lack; "have": all the sender holds)

Float arrays travel as little-endian bytes: a Gauss–Newton exchange carries 6 numbers a separator
pose every CG iteration, and decoding lists of floats dominated the agents' time
(``docs/distributed.md``).  Exchange rows are float64 unless ``"dtype": "f4"`` says float32: CG's
preconditioned residual and the coarse modes' separator rows, which the sender rounded and
computes with itself (:class:`~swarmpose.gauss_newton.two_level.pcg.SolverOptions`); without
the key a message is byte for byte the float64 one.  Decoding gives the
:class:`~swarmpose.gauss_newton.two_level.stages.StageMessage` the stage runner consumes, with the
transport's ``inc``, ``k`` and ``stamp`` filled in.
"""

from __future__ import annotations

from typing import Any

import msgpack
import numpy as np

from swarmpose.gauss_newton.two_level.stages import DONE, EXCHANGE, GATHER, StageMessage, StagePayload
from swarmpose.runtime.wire import VERSION, Rejected, check_stamp, envelope, float_array, float_bytes, ids, is_int

MAX_STAGE_BYTES = 1 << 26
MAX_STAGE_ENTRIES = 1 << 20
MAX_STAGE_WIDTH = 4096
FLOAT32 = np.dtype("<f4")


def _pack_payload(payload: StagePayload | None) -> dict[str, Any] | None:
    if payload is None:
        return None
    if payload.kind == EXCHANGE and payload.rows is None:
        return {"kind": EXCHANGE}
    if payload.kind == EXCHANGE:
        rows = np.asarray(payload.rows, dtype=np.float64)
        packed = {"kind": EXCHANGE, "ids": [int(v) for v in np.asarray(payload.ids)], "width": int(rows.shape[1]),
                  "rows": np.ascontiguousarray(rows, dtype=FLOAT32).tobytes() if payload.single else float_bytes(rows)}
        return {**packed, "dtype": "f4"} if payload.single else packed
    if payload.kind == GATHER:
        known = payload.known or {}
        return {"kind": GATHER, "known": [[int(a), float_bytes(v)] for a, v in known.items()],
                "have": [int(a) for a in (payload.have if payload.have is not None else known)]}
    return {"kind": payload.kind}


def encode_stage_state(agent: int, inc: int, k: int, stamp: float, stage: int, current: StagePayload,
                       previous: StagePayload | None) -> bytes:
    """Pack a stage message."""
    return msgpack.packb({"v": VERSION, "id": agent, "inc": inc, "k": k, "stamp": float(stamp), "stage": int(stage),
                          "cur": _pack_payload(current), "prev": _pack_payload(previous)})


def _exchange(value: dict[str, Any]) -> StagePayload | Rejected:
    if not {"ids", "width", "rows"} & value.keys():
        return StagePayload(EXCHANGE)  # the rows went out in an earlier message
    if not {"ids", "width", "rows"} <= value.keys():
        return Rejected("schema")
    poses = ids(value["ids"])
    width = value["width"]
    if isinstance(poses, Rejected) or not is_int(width) or not 0 <= width <= MAX_STAGE_WIDTH:
        return Rejected("type")
    dtype = value.get("dtype", "f8")
    if dtype not in ("f4", "f8"):
        return Rejected("type")
    single, length = dtype == "f4", poses.size * width
    rows = _float32_array(value["rows"], length) if single else float_array(value["rows"], length)
    if isinstance(rows, Rejected):
        return rows
    return StagePayload(EXCHANGE, ids=poses, rows=rows.reshape(poses.size, width), single=single)


def _float32_array(value: Any, length: int) -> np.ndarray | Rejected:
    """float32 values from msgpack bytes (as float64): the right length and all finite."""
    if not isinstance(value, bytes):
        return Rejected("type")
    if len(value) != length * FLOAT32.itemsize:
        return Rejected("shape")
    arr = np.frombuffer(value, dtype=FLOAT32).astype(np.float64)
    if not np.all(np.isfinite(arr)):
        return Rejected("nonfinite")
    return arr


def _gather(value: dict[str, Any]) -> StagePayload | Rejected:
    known, have = value.get("known"), value.get("have")
    if not isinstance(known, list) or not isinstance(have, list):
        return Rejected("schema")
    holders = ids(have)
    if isinstance(holders, Rejected):
        return holders
    out: dict[int, np.ndarray] = {}
    for entry in known:
        if not (isinstance(entry, list) and len(entry) == 2 and is_int(entry[0]) and entry[0] >= 0):
            return Rejected("type")
        values = float_array(entry[1], None)
        if isinstance(values, Rejected):
            return values
        out[entry[0]] = values
    return StagePayload(GATHER, known=out, have=tuple(int(a) for a in holders))


def _payload(value: Any) -> StagePayload | Rejected:
    if not isinstance(value, dict) or value.get("kind") not in (EXCHANGE, GATHER, DONE):
        return Rejected("schema")
    if value["kind"] == DONE:
        return StagePayload(DONE)
    return _exchange(value) if value["kind"] == EXCHANGE else _gather(value)


def decode_stage_state(payload: bytes, key_id: int) -> StageMessage | Rejected:
    """Validate and decode a stage message received on ``agent/<key_id>/state``."""
    msg = envelope(payload, key_id, MAX_STAGE_BYTES, {"id", "inc", "k", "stamp", "stage", "cur", "prev"},
                   max_array=MAX_STAGE_ENTRIES, max_bin=MAX_STAGE_BYTES)
    if isinstance(msg, Rejected):
        return msg
    if not (is_int(msg["inc"]) and is_int(msg["k"]) and msg["k"] >= 0 and is_int(msg["stage"]) and msg["stage"] >= 0):
        return Rejected("type")
    stamp = check_stamp(msg["stamp"])
    if stamp is not None:
        return stamp
    current = _payload(msg["cur"])
    if isinstance(current, Rejected):
        return current
    previous = None if msg["prev"] is None else _payload(msg["prev"])
    if isinstance(previous, Rejected):
        return previous
    return StageMessage(id=msg["id"], stage=msg["stage"], current=current, previous=previous, inc=msg["inc"],
                        k=msg["k"], stamp=float(msg["stamp"]))
