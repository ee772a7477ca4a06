"""The one shape a report gives a team's estimate in, for every estimator: key ``poses``.

``[{"id": pose id, "owner": agent, "t": [d], "R": [[d×d]], "q": [qx, qy, qz, qw]}, ...]`` sorted by
id; in 2-D ``t`` has 2 entries, ``R`` is 2×2 and ``q`` the quaternion of the yaw about z.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.geometry import so2, so3


def quaternions(R: np.ndarray) -> np.ndarray:
    """``(n, 4)`` quaternions ``(qx, qy, qz, qw)``, ``qw ≥ 0``, of 3-D or 2-D (yaw about z) rotations."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape[-1] == 3:
        return so3.to_quaternion(R)
    half = 0.5 * so2.log(R)
    q = np.stack([np.zeros_like(half), np.zeros_like(half), np.sin(half), np.cos(half)], axis=-1)
    return np.where(q[..., 3:4] < 0.0, -q, q)


def pose_entries(ids: np.ndarray, owner: np.ndarray, t: np.ndarray, R: np.ndarray) -> list[dict[str, Any]]:
    """The report's ``poses`` of poses ``ids`` (any order) with their owners and ``(t, R)``."""
    order = np.argsort(ids, kind="stable")
    q = quaternions(R)
    return [{"id": int(ids[k]), "owner": int(owner[k]), "t": t[k].tolist(), "R": R[k].tolist(), "q": q[k].tolist()}
            for k in order]


def finite_pose_entries(ids: np.ndarray, owner: np.ndarray, t: np.ndarray, R: np.ndarray) -> list[dict[str, Any]]:
    """:func:`pose_entries`, or none for a diverged estimate (a non-finite pose has no quaternion)."""
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(R))):
        return []
    return pose_entries(ids, owner, t, R)


def read_pose_entries(entries: Any, source: str = "report") -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(ids, owner, t, R)`` of a report's ``poses``; a one-line error naming the entry when malformed."""
    if not isinstance(entries, list) or not entries:
        raise SwarmposeError(f"{source}: poses: expected a non-empty list")
    try:
        ids = np.array([int(e["id"]) for e in entries], dtype=np.int64)
        owner = np.array([int(e["owner"]) for e in entries], dtype=np.int64)
        t = np.array([e["t"] for e in entries], dtype=np.float64)
        R = np.array([e["R"] for e in entries], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise SwarmposeError(f"{source}: poses: every entry needs id, owner, t and R ({exc})") from None
    d = t.shape[1] if t.ndim == 2 else 0
    if d not in (2, 3) or R.shape != (len(entries), d, d) or not np.all(np.isfinite(t)) or not np.all(np.isfinite(R)):
        raise SwarmposeError(f"{source}: poses: t must have 2 or 3 finite entries and R be d×d")
    return ids, owner, t, R
