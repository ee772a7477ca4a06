"""Messages of the ``gauss-newton`` estimator: multi-pose states and pose-graph measurements.

::

    state:    {"v": 1, "id", "inc", "k", "stamp", "phase": str, "settled": bool,
               "ids": [pose ids], "t": [d·s floats], "R": [d²·s floats]}
              (the block method's separator poses; R holds the relaxed blocks in the
              "rotation" phase of the chordal start); a robust agent (``--robust``) adds
              "robust": {"stage", "ready", "done", "value", "hops", "previous",
                         "wi": [pose ids], "wj": [pose ids], "w": [floats], "wp": [floats]}
              (:mod:`swarmpose.gauss_newton.robust.agent`), and its "k" is its round; without
              it the message is as before
    meas:     {"v": 1, "id", "dimension", "estimator": "gauss-newton", "owned": [pose ids],
               "neighbours": [agent ids], "meas": [{"i", "j", "t", "R", "kappa", "tau"}, ...]}
              (the measurements whose first pose the agent owns, each counted once in the team)
    estimate: a state message with every owned pose (served by the ``estimate`` queryable,
              by both methods)

One type, :class:`PoseState`, is both what the block method computes and what travels: the
transport's ``inc`` and ``stamp`` are zero until the runtime publishes it, and ``k`` is the
sender's version (the receivers keep the newest).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import msgpack
import numpy as np

from swarmpose.runtime.wire import (
    MAX_MEAS_BYTES,
    VERSION,
    Rejected,
    check_stamp,
    envelope,
    floats,
    ids,
    is_int,
    relative_pose,
)

if TYPE_CHECKING:
    from swarmpose.problem.local_graph import LocalGraph

NAME = "gauss-newton"
MAX_POSE_STATE_BYTES = 1 << 22
# Relaxed chordal blocks are not rotations, but a sane one has entries of order 1.
MAX_BLOCK_ENTRY = 1e3


@dataclass(frozen=True)
class RobustFields:
    """A robust agent's GNC state (:mod:`swarmpose.gauss_newton.robust.agent`): its outer step
    ``stage``, whether it is ready to leave it, whether the team's run is ``done``, the flooded
    value of the stage with the number of hops it covers and the final one of the previous stage,
    and the weights of the measurements it decides on a separator (pose ids ``wi → wj``, in its
    local order) for this stage (``w``) and the previous one (``wp``)."""

    stage: int
    ready: bool
    done: bool
    value: float
    hops: int
    previous: float
    wi: np.ndarray
    wj: np.ndarray
    w: np.ndarray
    wp: np.ndarray


@dataclass(frozen=True)
class PoseState:
    """Poses of one agent: ``ids (s,)``, ``t (s, d)``, ``R (s, d, d)``, its phase and settled flag,
    its version ``k``, and — once on the wire — its incarnation and clock."""

    id: int
    k: int
    phase: str
    settled: bool
    ids: np.ndarray
    t: np.ndarray
    R: np.ndarray
    inc: int = 0
    stamp: float = 0.0
    robust: RobustFields | None = None

    @property
    def nbytes(self) -> int:
        """Payload size as float64: ``s·(d + d²)·8`` (96 bytes a pose in 3-D; ids and header not counted)."""
        return int(self.t.nbytes + self.R.nbytes)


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
                      t: np.ndarray, R: np.ndarray, robust: RobustFields | None = None) -> bytes:
    """Pack a multi-pose state (float64 lists; about 110 bytes a pose in 3-D), with the ``robust``
    map only when given."""
    msg = {
        "v": VERSION, "id": agent, "inc": inc, "k": k, "stamp": float(stamp), "phase": phase, "settled": bool(settled),
        "ids": [int(v) for v in ids], "t": np.asarray(t, dtype=np.float64).ravel().tolist(),
        "R": np.asarray(R, dtype=np.float64).ravel().tolist(),
    }
    if robust is not None:
        msg["robust"] = {
            "stage": int(robust.stage), "ready": bool(robust.ready), "done": bool(robust.done),
            "value": float(robust.value), "hops": int(robust.hops), "previous": float(robust.previous),
            "wi": [int(v) for v in robust.wi], "wj": [int(v) for v in robust.wj],
            "w": np.asarray(robust.w, dtype=np.float64).tolist(),
            "wp": np.asarray(robust.wp, dtype=np.float64).tolist(),
        }
    return msgpack.packb(msg)


ROBUST_KEYS = {"stage", "ready", "done", "value", "hops", "previous", "wi", "wj", "w", "wp"}


def decode_robust(value: object) -> RobustFields | Rejected:
    """Validate a state's ``robust`` map: integer stage and hops ≥ 0, bool flags, finite values,
    pose-id lists of one length and weights of that length in [0, 1]."""
    if not isinstance(value, dict) or not ROBUST_KEYS <= value.keys():
        return Rejected("schema")
    if not (is_int(value["stage"]) and value["stage"] >= 0 and is_int(value["hops"]) and value["hops"] >= 0
            and isinstance(value["ready"], bool) and isinstance(value["done"], bool)):
        return Rejected("type")
    scalars = floats([value["value"], value["previous"]], 2)
    if isinstance(scalars, Rejected):
        return scalars
    wi, wj = ids(value["wi"]), ids(value["wj"])
    if isinstance(wi, Rejected) or isinstance(wj, Rejected):
        return Rejected("type")
    if wi.size != wj.size:
        return Rejected("shape")
    w, wp = floats(value["w"], wi.size), floats(value["wp"], wi.size)
    if isinstance(w, Rejected):
        return w
    if isinstance(wp, Rejected):
        return wp
    if np.any((w < 0.0) | (w > 1.0)) or np.any((wp < 0.0) | (wp > 1.0)):
        return Rejected("shape")
    return RobustFields(stage=value["stage"], ready=value["ready"], done=value["done"], value=float(scalars[0]),
                        hops=value["hops"], previous=float(scalars[1]), wi=wi, wj=wj, w=w, wp=wp)


def decode_pose_state(payload: bytes, key_id: int, dimension: int = 3) -> PoseState | Rejected:
    """Validate and decode a multi-pose state received on ``agent/<key_id>/state`` (or ``estimate``)."""
    msg = envelope(
        payload, key_id, MAX_POSE_STATE_BYTES, {"id", "inc", "k", "stamp", "phase", "settled", "ids", "t", "R"}
    )
    if isinstance(msg, Rejected):
        return msg
    if not (is_int(msg["inc"]) and is_int(msg["k"]) and msg["k"] >= 0 and isinstance(msg["phase"], str)
            and isinstance(msg["settled"], bool)):
        return Rejected("type")
    stamp = check_stamp(msg["stamp"])
    if stamp is not None:
        return stamp
    poses = ids(msg["ids"])
    if isinstance(poses, Rejected):
        return poses
    s = len(poses)
    t = floats(msg["t"], s * dimension)
    if isinstance(t, Rejected):
        return t
    R = floats(msg["R"], s * dimension * dimension)
    if isinstance(R, Rejected):
        return R
    if s and np.abs(R).max() > MAX_BLOCK_ENTRY:
        return Rejected("shape")
    robust = None if "robust" not in msg else decode_robust(msg["robust"])
    if isinstance(robust, Rejected):
        return robust
    return PoseState(id=msg["id"], inc=msg["inc"], k=msg["k"], stamp=float(msg["stamp"]), phase=msg["phase"],
                     settled=msg["settled"], ids=poses, t=t.reshape(s, dimension), R=R.reshape(s, dimension, dimension),
                     robust=robust)


def encode_pose_measurements(agent: int, dimension: int, owned: np.ndarray, neighbours: list[int], i: np.ndarray,
                             j: np.ndarray, t: np.ndarray, R: np.ndarray, kappa: np.ndarray, tau: np.ndarray) -> bytes:
    """Pack a ``gauss-newton`` agent's poses and measurements."""
    meas = [{"i": int(i[k]), "j": int(j[k]), "t": [float(v) for v in t[k]], "R": [float(v) for v in R[k].ravel()],
             "kappa": float(kappa[k]), "tau": float(tau[k])} for k in range(len(i))]
    return msgpack.packb({"v": VERSION, "id": agent, "dimension": dimension, "estimator": NAME,
                          "owned": [int(v) for v in owned], "neighbours": [int(a) for a in neighbours], "meas": meas})


def pose_measurements(local: LocalGraph) -> bytes:
    """The ``meas`` reply of a robot-trajectory agent: its poses and the measurements whose first
    pose it owns (each counted once in the team)."""
    g = local.graph
    own = g.i < local.k
    every = np.concatenate([local.poses, local.foreign])
    return encode_pose_measurements(local.agent, g.dimension, local.poses, local.neighbours, every[g.i[own]],
                                    every[g.j[own]], g.t[own], g.R[own], g.kappa[own], g.tau[own])


def decode_pose_measurements(payload: bytes, key_id: int) -> PoseMeasurementSet | Rejected:
    """Validate and decode a ``gauss-newton`` agent's ``meas`` reply."""
    msg = envelope(payload, key_id, MAX_MEAS_BYTES, {"id", "dimension", "estimator", "owned", "neighbours", "meas"})
    if isinstance(msg, Rejected):
        return msg
    d = msg["dimension"]
    if d not in (2, 3) or msg["estimator"] != NAME:
        return Rejected("type")
    owned, nbrs = ids(msg["owned"]), ids(msg["neighbours"])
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
        if not (is_int(e["i"]) and is_int(e["j"]) and e["i"] >= 0 and e["j"] >= 0 and e["i"] != e["j"]):
            return Rejected("type")
        relative = relative_pose(e, d)
        if isinstance(relative, Rejected):
            return relative
        w = floats([e["kappa"], e["tau"]], 2)
        if isinstance(w, Rejected):
            return w
        if np.any(w <= 0):
            return Rejected("shape")
        i[k], j[k], (t[k], R[k]), (kappa[k], tau[k]) = e["i"], e["j"], relative, w
    return PoseMeasurementSet(id=msg["id"], dimension=d, estimator=NAME, owned=owned, to=nbrs, i=i, j=j,
                              t=t, R=R, kappa=kappa, tau=tau)
