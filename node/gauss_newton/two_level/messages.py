"""Stage messages of the ``two-level`` method, on the agent's ``state`` key (stage protocol 2).

::

    state:  {"v": 1, "sv": 2, "id", "inc", "k", "stamp", "stage": int, "seq": int,
             "acks": [[agent id, seq], ...], "cur": P, "prev": P | null}
            P = {"kind": "exchange", "ids": [pose ids], "width": w, "dtype": "f4" | "f8",
                 "rows": bin(w·len(ids) values), "have": [agent ids]}
              | {"kind": "gather", "known": [[agent id, bin(float64)], ...], "have": [agent ids]}
              | {"kind": "done"}

``sv`` is the stage protocol's version: 2 added ``seq``, ``acks``, the exchanges' ``have`` and
``dtype`` — the previous stage's payload is no longer repeated in every message, only sent to a
neighbour that took a message and still lacks it (:mod:`swarmpose.gauss_newton.two_level.stages`).
``have``: the neighbours whose rows (exchange) or the agents whose contributions (gather) the
sender holds for its stage; ``known``: the contributions this message carries.

Float arrays travel as little-endian bytes: a Gauss–Newton exchange carries 6 numbers a separator
pose every CG iteration, and decoding lists of floats dominated the agents' time
(``docs/distributed.md``).  CG's vectors and the coarse modes travel as float32 (``"f4"``, the
sender rounded them and computes with the rounded values), everything else as float64.
Decoding gives the :class:`~swarmpose.gauss_newton.two_level.stages.StageMessage` the stage runner
consumes, with the transport's ``inc``, ``k`` and ``stamp`` filled in.
"""

from __future__ import annotations

from typing import Any

import msgpack
import numpy as np

from swarmpose.gauss_newton.two_level.stages import DONE, EXCHANGE, GATHER, StageMessage, StagePayload
from swarmpose.runtime.wire import VERSION, Rejected, check_stamp, envelope, float_array, float_bytes, ids, is_int

STAGE_PROTOCOL = 2
MAX_STAGE_BYTES = 1 << 26
MAX_STAGE_ENTRIES = 1 << 20
MAX_STAGE_WIDTH = 4096
FLOAT32 = np.dtype("<f4")


def _pack_payload(payload: StagePayload | None) -> dict[str, Any] | None:
    if payload is None:
        return None
    have = [int(a) for a in (payload.have or ())]
    if payload.kind == EXCHANGE:
        rows = np.asarray(payload.rows, dtype=np.float64)
        data = np.ascontiguousarray(rows, dtype=FLOAT32).tobytes() if payload.single else float_bytes(rows)
        return {"kind": EXCHANGE, "ids": [int(v) for v in np.asarray(payload.ids)], "width": int(rows.shape[1]),
                "dtype": "f4" if payload.single else "f8", "rows": data, "have": have}
    if payload.kind == GATHER:
        known = payload.known or {}
        return {"kind": GATHER, "known": [[int(a), float_bytes(v)] for a, v in known.items()],
                "have": have if payload.have is not None else [int(a) for a in known]}
    return {"kind": payload.kind}


def encode_stage_state(agent: int, inc: int, k: int, stamp: float, msg: StageMessage) -> bytes:
    """Pack a stage message (its ``inc``, ``k`` and ``stamp`` are the transport's arguments)."""
    return msgpack.packb({"v": VERSION, "sv": STAGE_PROTOCOL, "id": agent, "inc": inc, "k": k, "stamp": float(stamp),
                          "stage": int(msg.stage), "seq": int(msg.seq),
                          "acks": [[int(a), int(s)] for a, s in msg.acks.items()],
                          "cur": _pack_payload(msg.current), "prev": _pack_payload(msg.previous)})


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


def _exchange(value: dict[str, Any], have: np.ndarray) -> StagePayload | Rejected:
    if not {"ids", "width", "rows", "dtype"} <= value.keys():
        return Rejected("schema")
    poses = ids(value["ids"])
    width, dtype = value["width"], value["dtype"]
    if isinstance(poses, Rejected) or not is_int(width) or not 0 <= width <= MAX_STAGE_WIDTH or \
            dtype not in ("f4", "f8"):
        return Rejected("type")
    single = dtype == "f4"
    rows = _float32_array(value["rows"], poses.size * width) if single else float_array(value["rows"],
                                                                                          poses.size * width)
    if isinstance(rows, Rejected):
        return rows
    return StagePayload(EXCHANGE, ids=poses, rows=rows.reshape(poses.size, width), have=tuple(have.tolist()),
                        single=single)


def _gather(value: dict[str, Any], have: np.ndarray) -> StagePayload | Rejected:
    known = value.get("known")
    if not isinstance(known, list):
        return Rejected("schema")
    out: dict[int, np.ndarray] = {}
    for entry in known:
        if not (isinstance(entry, list) and len(entry) == 2 and is_int(entry[0]) and entry[0] >= 0):
            return Rejected("type")
        values = float_array(entry[1], None)
        if isinstance(values, Rejected):
            return values
        out[entry[0]] = values
    return StagePayload(GATHER, known=out, have=tuple(have.tolist()))


def _payload(value: Any) -> StagePayload | Rejected:
    if not isinstance(value, dict) or value.get("kind") not in (EXCHANGE, GATHER, DONE):
        return Rejected("schema")
    if value["kind"] == DONE:
        return StagePayload(DONE)
    if "have" not in value:
        return Rejected("schema")
    have = ids(value["have"])
    if isinstance(have, Rejected):
        return have
    return _exchange(value, have) if value["kind"] == EXCHANGE else _gather(value, have)


def _acks(value: Any) -> dict[int, int] | Rejected:
    if not isinstance(value, list) or not all(isinstance(e, list) and len(e) == 2 and is_int(e[0]) and is_int(e[1])
                                              and e[0] >= 0 and e[1] >= 0 for e in value):
        return Rejected("type")
    return {int(a): int(s) for a, s in value}


def decode_stage_state(payload: bytes, key_id: int) -> StageMessage | Rejected:
    """Validate and decode a stage message received on ``agent/<key_id>/state``."""
    msg = envelope(payload, key_id, MAX_STAGE_BYTES, {"sv", "id", "inc", "k", "stamp", "stage", "seq", "acks", "cur",
                                                      "prev"}, max_array=MAX_STAGE_ENTRIES, max_bin=MAX_STAGE_BYTES)
    if isinstance(msg, Rejected):
        return msg
    if not is_int(msg["sv"]) or msg["sv"] != STAGE_PROTOCOL:
        return Rejected("version")
    if not (is_int(msg["inc"]) and is_int(msg["k"]) and msg["k"] >= 0 and is_int(msg["stage"]) and msg["stage"] >= 0
            and is_int(msg["seq"]) and msg["seq"] >= 0):
        return Rejected("type")
    stamp = check_stamp(msg["stamp"])
    if stamp is not None:
        return stamp
    acks = _acks(msg["acks"])
    if isinstance(acks, Rejected):
        return acks
    current = _payload(msg["cur"])
    if isinstance(current, Rejected):
        return current
    previous = None if msg["prev"] is None else _payload(msg["prev"])
    if isinstance(previous, Rejected):
        return previous
    return StageMessage(id=msg["id"], stage=msg["stage"], current=current, previous=previous, inc=msg["inc"],
                        k=msg["k"], stamp=float(msg["stamp"]), seq=msg["seq"], acks=acks)
