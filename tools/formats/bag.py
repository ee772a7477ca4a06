"""A team's estimates as a ROS 2 bag (one MCAP file), written without ROS.

Per observer update, :meth:`TeamBag.write` logs three messages at the same stamp:

* ``/swarmpose/poses`` — ``geometry_msgs/msg/PoseArray``, ``header.frame_id`` ``map``, the
  team's poses in pose-id order;
* ``/tf`` — ``tf2_msgs/msg/TFMessage``, one ``geometry_msgs/msg/TransformStamped`` per pose,
  parent ``map``, child ``pose_<id>`` (:data:`CHILD_FRAME`);
* ``/swarmpose/distance`` — ``std_msgs/msg/Float64``, the observer's convergence measure (the
  relative distance to the equilibrium set for consensus teams, the relative cost gap for
  gauss-newton teams).

2-D teams are written at z = 0 with the yaw as a rotation about z.  Messages are CDR-encoded
by ``mcap-ros2-support`` against the ROS 2 message definitions below, which the file carries
as its schemas (``ros2msg``): Foxglove and ``ros2 bag play`` read them from the file
(docs/results.md).  :class:`BagRecorder` is the observer's ``on_tick`` callback that feeds one.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.tools.formats.poses import quaternions

if TYPE_CHECKING:
    from swarmpose.tools.observe.observer import Observer

POSES_TOPIC, TF_TOPIC, DISTANCE_TOPIC = "/swarmpose/poses", "/tf", "/swarmpose/distance"
FRAME = "map"
CHILD_FRAME = "pose_{id}"
# builtin_interfaces/Time counts seconds in an int32.
MAX_STAMP_NS = 2**31 * 1_000_000_000

_RULE = "=" * 80
_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec"
_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id"
_POINT = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z"
_VECTOR = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z"
_QUATERNION = "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w"
_POSE = "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation"
_TRANSFORM = "MSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation"
_STAMPED = ("MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n"
            "geometry_msgs/Transform transform")


def _definition(body: str, *dependencies: str) -> str:
    """A ROS 2 concatenated message definition: the type's fields, then each dependency after a rule."""
    return "\n".join([body, *(f"{_RULE}\n{dep}" for dep in dependencies)]) + "\n"


# The ROS 2 (Jazzy) definitions of the three message types, with every type they use.
SCHEMAS = {
    "geometry_msgs/msg/PoseArray": _definition("std_msgs/Header header\ngeometry_msgs/Pose[] poses",
                                               _HEADER, _TIME, _POSE, _POINT, _QUATERNION),
    "tf2_msgs/msg/TFMessage": _definition("geometry_msgs/TransformStamped[] transforms",
                                          _STAMPED, _HEADER, _TIME, _TRANSFORM, _VECTOR, _QUATERNION),
    "std_msgs/msg/Float64": _definition("float64 data"),
}
TOPIC_TYPES = {POSES_TOPIC: "geometry_msgs/msg/PoseArray", TF_TOPIC: "tf2_msgs/msg/TFMessage",
               DISTANCE_TOPIC: "std_msgs/msg/Float64"}


def positions(t: np.ndarray) -> np.ndarray:
    """``(n, 3)`` positions of ``(n, d)`` translations (2-D ones at z = 0)."""
    t = np.asarray(t, dtype=np.float64)
    return t if t.shape[-1] == 3 else np.column_stack([t, np.zeros(len(t))])


def _check_stamp(stamp_ns: int) -> None:
    if not 0 <= stamp_ns < MAX_STAMP_NS:
        raise SwarmposeError(f"stamp {stamp_ns} ns is outside a ROS 2 time (0 to 2^31 s after the epoch)")


def _xyz(v: np.ndarray) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _xyzw(q: np.ndarray) -> dict[str, float]:
    return {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])}


class TeamBag:
    """A ROS 2 bag (MCAP) of a team's poses over time; use as a context manager.

    ``TeamBag(path)`` creates ``path`` (an existing file is replaced); :meth:`write` adds one
    update; leaving the ``with`` block (or :meth:`close`) writes the MCAP summary, without which
    readers must scan the whole file.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self._file = self.path.open("wb")
        except OSError as exc:
            raise SwarmposeError(f"cannot write {self.path}: {exc.strerror}") from None
        from mcap_ros2.writer import Writer  # here: an observer that records no bag never imports it

        self._writer = Writer(self._file)
        self._schemas = {name: self._writer.register_msgdef(name, text) for name, text in SCHEMAS.items()}
        self.counts = dict.fromkeys(TOPIC_TYPES, 0)

    def write(self, stamp_ns: int, ids: np.ndarray | list[int], t: np.ndarray, R: np.ndarray,
              distance: float | None) -> None:
        """One update at ``stamp_ns`` (ns since the Unix epoch): poses ``ids`` with ``t (n, d)``,
        ``R (n, d, d)``; ``distance`` None writes no ``/swarmpose/distance`` message."""
        ids = [int(a) for a in ids]
        xyz, q = positions(t), quaternions(R)
        if not (len(ids) == len(xyz) == len(q)):
            raise SwarmposeError(f"{len(ids)} pose ids for {len(xyz)} translations and {len(q)} rotations")
        _check_stamp(stamp_ns)
        stamp = {"sec": int(stamp_ns // 1_000_000_000), "nanosec": int(stamp_ns % 1_000_000_000)}
        header = {"stamp": stamp, "frame_id": FRAME}
        poses = [{"position": _xyz(p), "orientation": _xyzw(r)} for p, r in zip(xyz, q, strict=True)]
        self._log(POSES_TOPIC, {"header": header, "poses": poses}, stamp_ns)
        transforms = [{"header": header, "child_frame_id": CHILD_FRAME.format(id=a),
                       "transform": {"translation": _xyz(p), "rotation": _xyzw(r)}}
                      for a, p, r in zip(ids, xyz, q, strict=True)]
        self._log(TF_TOPIC, {"transforms": transforms}, stamp_ns)
        if distance is not None:
            self.write_distance(stamp_ns, distance)

    def write_distance(self, stamp_ns: int, distance: float) -> None:
        """A ``/swarmpose/distance`` message alone (a simulation's curve between its pose sets)."""
        _check_stamp(stamp_ns)
        self._log(DISTANCE_TOPIC, {"data": float(distance)}, stamp_ns)

    def _log(self, topic: str, message: dict[str, Any], stamp_ns: int) -> None:
        self._writer.write_message(topic, self._schemas[TOPIC_TYPES[topic]], message, log_time=int(stamp_ns),
                                   publish_time=int(stamp_ns), sequence=self.counts[topic])
        self.counts[topic] += 1

    def close(self) -> None:
        """Finish the MCAP file (summary and footer) and close it; safe to call twice."""
        if not self._file.closed:
            self._writer.finish()
            self._file.close()

    def __enter__(self) -> TeamBag:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


class BagRecorder:
    """Records an observed team into a :class:`TeamBag`: pass :meth:`tick` as ``observe``'s ``on_tick``.

    One message set is written each time the observer re-evaluated the distance (its
    ``history`` grew) with every agent's estimate at hand — at most one per ``period_s`` of the
    observer's clock (0: every one; encoding a set of thousands of poses takes a good fraction
    of the observer's 0.1 s poll, docs/results.md) — stamped with the wall clock of that
    evaluation (the observer's clock started at wall time ``epoch_ns``, by default read at the
    first tick).  Use as a context manager, or call :meth:`close` when the observation ends.
    """

    def __init__(self, path: str | Path, epoch_ns: int | None = None, period_s: float = 0.0) -> None:
        self.bag = TeamBag(path)
        self.epoch_ns = epoch_ns
        self.period_s = period_s
        self.written = 0
        self._seen = 0
        self._last_s = -math.inf

    def tick(self, observer: Observer) -> None:
        """Write the observer's latest evaluation, if it made a new one."""
        if self.epoch_ns is None:
            self.epoch_ns = time.time_ns() - int(observer.elapsed() * 1e9)
        judge, history = observer.judge, observer.history
        if history.count == self._seen or history.last is None:
            return
        self._seen = history.count
        at_s = history.last[0]
        if judge is None or not set(judge.agents) <= observer.estimates.keys() or at_s - self._last_s < self.period_s:
            return
        t, R = judge.poses(observer.estimates)
        self.bag.write(self.epoch_ns + int(round(at_s * 1e9)), judge.pose_ids, t, R, observer.distance)
        self._last_s = at_s
        self.written += 1

    def close(self) -> None:
        self.bag.close()

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
