"""Trajectory files, the formats evo reads: TUM and KITTI odometry poses.

* TUM: one pose a line, ``stamp tx ty tz qx qy qz qw`` (quaternion normalised on reading);
* KITTI: one pose a line, the 12 numbers of the row-major 3×4 matrix ``[R | t]``, no stamps (the
  poses are stamped ``0 … n−1``).  KITTI files print rotations to about 7 digits, so a rotation
  within :data:`ROTATION_TOLERANCE` of SO(3) is accepted and replaced by the nearest rotation.

``#`` starts a comment (whole line or trailing), blank lines are skipped.
:func:`read_trajectory` tells the two apart by the number of numbers on the first pose line.
Every malformed line raises :class:`InputError` ``FILE:LINE: what``.  The writers take 3-D poses,
or 2-D ones (``t`` (n, 2), ``R`` (n, 2, 2)), which they write at z = 0 rotated about z.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarmpose.errors import InputError
from swarmpose.files import write_atomically
from swarmpose.geometry import so2, so3
from swarmpose.tools.formats.text import data_lines, read_text

TUM, KITTI = "TUM", "KITTI"
FIELDS = {TUM: ("stamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"),
          KITTI: ("r11", "r12", "r13", "tx", "r21", "r22", "r23", "ty", "r31", "r32", "r33", "tz")}
LAYOUT = {TUM: "stamp tx ty tz qx qy qz qw", KITTI: "row-major 3×4 [R|t]"}
# How far from SO(3) (orthonormality/det error) a KITTI rotation may be.
ROTATION_TOLERANCE = 1e-4


@dataclass(frozen=True)
class Trajectory:
    """``n`` poses: stamps ``(n,)``, positions ``t`` ``(n, 3)`` and rotations ``R`` ``(n, 3, 3)``
    (body to world, as TUM's and KITTI's poses are)."""

    stamps: np.ndarray
    t: np.ndarray
    R: np.ndarray

    @property
    def n(self) -> int:
        """Number of poses."""
        return int(self.t.shape[0])


def _values(path: str, rows: list[tuple[int, list[str]]], kind: str) -> np.ndarray:
    """The numbers of every pose line of a ``kind`` file, ``(n, 8 | 12)``, or the first bad line's error."""
    names = FIELDS[kind]
    if not rows:
        raise InputError(path, None, "no poses")
    for lineno, tokens in rows:
        if len(tokens) != len(names):
            raise InputError(path, lineno, f"{kind} line has {len(tokens)} numbers, expected {len(names)} "
                                           f"({LAYOUT[kind]})")
    try:
        values = np.array([tokens for _, tokens in rows], dtype=np.float64)
    except ValueError:
        values = np.array([[_number(path, lineno, kind, index, token) for index, token in enumerate(tokens)]
                           for lineno, tokens in rows])
    bad = ~np.isfinite(values)
    if bad.any():
        k = int(np.flatnonzero(bad.any(axis=1))[0])
        index = int(np.flatnonzero(bad[k])[0])
        raise InputError(path, rows[k][0], f"{kind} field {index + 1} ({names[index]}) is not finite: "
                                           f"{rows[k][1][index]!r}")
    return values


def _number(path: str, lineno: int, kind: str, index: int, token: str) -> float:
    try:
        return float(token)
    except ValueError:
        raise InputError(path, lineno, f"{kind} field {index + 1} ({FIELDS[kind][index]}) is not a number: "
                                       f"{token!r}") from None


def _tum(path: str, linenos: list[int], values: np.ndarray) -> Trajectory:
    quaternions = values[:, 4:8]
    problem = so3.quaternion_problem(quaternions)
    if problem is not None:
        k, what = problem
        raise InputError(path, linenos[k], f"TUM quaternion {what}")
    return Trajectory(values[:, 0].copy(), values[:, 1:4].copy(), so3.from_quaternion(quaternions))


def _kitti(path: str, linenos: list[int], values: np.ndarray) -> Trajectory:
    poses = values.reshape(-1, 3, 4)
    error = so3.rotation_error(poses[:, :, :3])
    far = np.flatnonzero(~(error <= ROTATION_TOLERANCE))
    if far.size:
        k = int(far[0])
        raise InputError(path, linenos[k], f"KITTI rotation is not a rotation (orthonormality/det error "
                                           f"{error[k]:.3g} > {ROTATION_TOLERANCE:g})")
    return Trajectory(np.arange(len(values), dtype=np.float64), poses[:, :, 3].copy(), so3.project(poses[:, :, :3]))


def _read(path: str | Path, kind: str | None) -> Trajectory:
    """A ``kind`` file, or (``None``) whichever the first pose line's count of numbers says."""
    path = str(path)
    rows = list(data_lines(read_text(path)))
    if kind is None:
        counts = {len(names): name for name, names in FIELDS.items()}
        if rows and len(rows[0][1]) not in counts:
            raise InputError(path, rows[0][0], f"{len(rows[0][1])} numbers: a trajectory line has 8 "
                                               f"(TUM: {LAYOUT[TUM]}) or 12 (KITTI: {LAYOUT[KITTI]})")
        kind = counts[len(rows[0][1])] if rows else TUM
    values = _values(path, rows, kind)
    linenos = [lineno for lineno, _ in rows]
    return _tum(path, linenos, values) if kind == TUM else _kitti(path, linenos, values)


def read_tum(path: str | Path) -> Trajectory:
    """Read a TUM trajectory file."""
    return _read(path, TUM)


def read_kitti(path: str | Path) -> Trajectory:
    """Read a KITTI odometry pose file (stamps ``0 … n−1``)."""
    return _read(path, KITTI)


def read_trajectory(path: str | Path) -> Trajectory:
    """Read a TUM or KITTI file, telling them apart by the 8 or 12 numbers of a line."""
    return _read(path, None)


def _three_d(t: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """3-D poses of 3-D or 2-D ones (2-D: at z = 0, rotated about z)."""
    t, R = np.asarray(t, dtype=np.float64), np.asarray(R, dtype=np.float64)
    if t.shape[-1] == 3:
        return t, R
    R3 = np.zeros((len(R), 3, 3))
    R3[:, :2, :2], R3[:, 2, 2] = R, 1.0
    return np.column_stack([t, np.zeros(len(t))]), R3


def _fmt(values: np.ndarray) -> str:
    return " ".join(repr(float(v)) for v in values)


def _stamp(stamp: np.generic) -> str:
    """Integer stamps (vertex ids) as integers, others with every digit."""
    return str(int(stamp)) if np.issubdtype(type(stamp), np.integer) else repr(float(stamp))


def write_tum(path: str | Path, stamps: np.ndarray, t: np.ndarray, R: np.ndarray) -> None:
    """Write ``stamp tx ty tz qx qy qz qw`` lines (``qw ≥ 0``); 2-D poses at z = 0 rotated about z."""
    stamps = np.asarray(stamps)
    if np.asarray(t).shape[-1] == 2:
        half = 0.5 * so2.log(R)
        q = np.column_stack([np.zeros((len(half), 2)), np.sin(half), np.cos(half)])
    else:
        q = so3.to_quaternion(R)
    xyz, _ = _three_d(t, R)
    rows = np.column_stack([xyz, q])
    write_atomically(path, "".join(f"{_stamp(stamps[k])} {_fmt(rows[k])}\n" for k in range(len(rows))))


def write_kitti(path: str | Path, t: np.ndarray, R: np.ndarray) -> None:
    """Write the row-major 3×4 ``[R | t]`` of every pose, one a line; 2-D poses at z = 0 rotated about z."""
    xyz, R3 = _three_d(t, R)
    rows = np.concatenate([R3, xyz[:, :, None]], axis=2).reshape(len(xyz), 12)
    write_atomically(path, "".join(f"{_fmt(row)}\n" for row in rows))

