"""Errors of an estimate to ground truth, frame-free (the estimate lives in an arbitrary frame).

Two alignments: :func:`pose_error_to_truth` (the reports of the simulators and the observer) moves
the estimate by the chordal mean of the rotations; :func:`absolute_pose_error` is evo's APE,
``evo_ape --align``: positions aligned by Umeyama's method without scale (:func:`align_positions`).
A ground-truth file goes with an estimate's poses by id, or else by order (:func:`truth_for_poses`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from swarmpose.consensus.consistency import fuse_graph
from swarmpose.errors import InputError, SwarmposeError
from swarmpose.geometry import rotation, so2
from swarmpose.problem.graph import PoseGraph
from swarmpose.problem.scenario import load_scenario
from swarmpose.tools.formats.trajectory import Trajectory, read_trajectory

if TYPE_CHECKING:
    from swarmpose.families import Judge


def _stats(values: np.ndarray) -> dict[str, float]:
    values = np.asarray(values, dtype=np.float64)
    return {"rms": float(np.sqrt(np.mean(values**2))), "max": float(values.max(initial=0.0))}


def _angles(R: np.ndarray) -> np.ndarray:
    return np.linalg.norm(rotation.log(R), axis=-1)


def rigid_alignment(truth_t: np.ndarray, truth_R: np.ndarray, t: np.ndarray,
                    Rh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rigid transform ``(R_g, t_g)`` that best moves the estimate ``(t, Rh)`` onto the truth:
    ``R_g = project(Σ_i R_i R̂_iᵀ)`` (chordal mean, the least-squares rotation
    ``argmin Σ‖R_g R̂_i − R_i‖²``), ``t_g = mean_i(t_i − R_g t̂_i)``."""
    Rg = rotation.project(np.einsum("kab,kcb->ac", truth_R, Rh))
    return Rg, (truth_t - np.einsum("ab,kb->ka", Rg, t)).mean(axis=0)


def pose_error_to_truth(truth_t: np.ndarray, truth_R: np.ndarray, t: np.ndarray, Rh: np.ndarray, edges: np.ndarray,
                        measurements: PoseGraph | None = None) -> dict[str, Any]:
    """Error of an estimate ``(t, Rh)`` to the ground truth, frame-free.

    The estimate lives in an arbitrary frame, so it is first moved by the rigid transform
    ``(R_g, t_g)`` that best aligns it (:func:`rigid_alignment`).
    Edge-wise errors need no alignment: for every edge the relative rotation
    ``∠((R_iᵀR_j)ᵀ R̂_iᵀR̂_j)`` and relative translation ``‖R̂_iᵀ(t̂_j − t̂_i) − R_iᵀ(t_j − t_i)‖``;
    ``measurement_*`` are the same for the (fused, one direction) raw measurements, the
    noise level to compare with.  Degrees and metres, RMS and max.
    """
    Rt, tt = truth_R, truth_t
    T = np.swapaxes
    Rg, tg = rigid_alignment(tt, Rt, t, Rh)
    rot = np.degrees(_angles(T(Rt, -1, -2) @ Rg @ Rh))
    trans = np.linalg.norm(np.einsum("ab,kb->ka", Rg, t) + tg - tt, axis=1)
    a, b = edges[:, 0], edges[:, 1]
    true_rel = T(Rt[a], -1, -2) @ Rt[b]
    true_t = np.einsum("kba,kb->ka", Rt[a], tt[b] - tt[a])
    rel_rot = np.degrees(_angles(T(true_rel, -1, -2) @ T(Rh[a], -1, -2) @ Rh[b]))
    rel_t = np.linalg.norm(np.einsum("kba,kb->ka", Rh[a], t[b] - t[a]) - true_t, axis=1)
    out: dict[str, Any] = {
        "rotation_deg": _stats(rot),
        "translation_m": _stats(trans),
        "relative_rotation_deg": _stats(rel_rot),
        "relative_translation_m": _stats(rel_t),
    }
    if measurements is not None:
        g = fuse_graph(measurements)
        fwd = g.i < g.j
        mi, mj = g.i[fwd], g.j[fwd]
        m_true_R = T(Rt[mi], -1, -2) @ Rt[mj]
        m_true_t = np.einsum("kba,kb->ka", Rt[mi], tt[mj] - tt[mi])
        out["measurement_relative_rotation_deg"] = _stats(np.degrees(_angles(T(m_true_R, -1, -2) @ g.R[fwd])))
        out["measurement_relative_translation_m"] = _stats(np.linalg.norm(g.t[fwd] - m_true_t, axis=1))
    out["alignment"] = "rigid: R_g = chordal mean of R_i R̂_iᵀ, t_g = mean of t_i − R_g t̂_i"
    return out


def align_positions(truth_t: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rigid ``(R_a, t_a)`` minimising ``Σ_k ‖R_a t_k + t_a − truth_k‖²``: Umeyama (1991) without
    scale, as ``evo_ape --align`` (``evo.core.geometry.umeyama_alignment``).

    ``C = (1/n) Σ (truth_k − mean truth)(t_k − mean t)ᵀ = U D Vᵀ``, ``R_a = U S Vᵀ`` with
    ``S = diag(1, …, 1, ±1)`` making ``det R_a = +1``, ``t_a = mean truth − R_a mean t``.  Positions
    in ``d`` dimensions with fewer than ``d − 1`` singular values of C above machine epsilon (evo's
    test: collinear in 3-D, all equal in 2-D) have no unique alignment: :class:`SwarmposeError`.
    """
    truth_t, t = np.asarray(truth_t, dtype=np.float64), np.asarray(t, dtype=np.float64)
    d = t.shape[1]
    mean_truth, mean_t = truth_t.mean(axis=0), t.mean(axis=0)
    C = (truth_t - mean_truth).T @ (t - mean_t) / len(t)
    U, D, Vt = np.linalg.svd(C)
    if np.count_nonzero(D > np.finfo(np.float64).eps) < d - 1:
        raise SwarmposeError(f"the {len(t)} positions are degenerate (collinear or coincident): "
                             "no unique rigid alignment (Umeyama, as evo_ape --align)")
    S = np.eye(d)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0.0:
        S[-1, -1] = -1.0
    R_a = U @ S @ Vt
    return R_a, mean_truth - R_a @ mean_t


def _statistics(values: np.ndarray) -> dict[str, float]:
    """evo's statistics of per-pose errors (its ``rmse`` is ``rms`` here)."""
    return {"rms": float(np.sqrt(np.mean(values**2))), "mean": float(np.mean(values)),
            "median": float(np.median(values)), "std": float(np.std(values)), "min": float(np.min(values)),
            "max": float(np.max(values))}


Poses = tuple[np.ndarray, np.ndarray] | Trajectory


def _poses(poses: Poses) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(poses, Trajectory):
        return poses.t, poses.R
    t, R = poses
    return np.asarray(t, dtype=np.float64), np.asarray(R, dtype=np.float64)


def absolute_pose_error(truth: Poses, estimate: Poses) -> dict[str, Any]:
    """The absolute pose error of ``estimate`` to ``truth`` — ``(t, R)`` pairs, ``(n, d)`` and
    ``(n, d, d)``, or :class:`Trajectory` — as ``evo_ape --align`` gives it (``evo.core.metrics.APE``
    after ``PoseTrajectory3D.align``).

    The estimate is moved by :func:`align_positions` (``R̂'_k = R_a R̂_k``, ``t̂'_k = R_a t̂_k + t_a``);
    then per pose the translation error ``‖t̂'_k − t_k‖`` (m) and the rotation error ``∠(R_kᵀ R̂'_k)``
    (degrees), each summarised as rms, mean, median, std, min, max.
    """
    (truth_t, truth_R), (t, R) = _poses(truth), _poses(estimate)
    if len(t) != len(truth_t):
        raise SwarmposeError(f"the estimate has {len(t)} poses and the truth {len(truth_t)}")
    R_a, t_a = align_positions(truth_t, t)
    aligned_t, aligned_R = t @ R_a.T + t_a, R_a @ R
    translation = np.linalg.norm(aligned_t - truth_t, axis=1)
    angle = np.degrees(rotation.angle(np.swapaxes(truth_R, -1, -2) @ aligned_R))
    return {"translation_m": _statistics(translation), "rotation_deg": _statistics(angle),
            "alignment": "rigid: Umeyama without scale on the positions (evo_ape --align)"}


@dataclass(frozen=True)
class Truth:
    """Ground truth of an estimate's poses, row k for the estimate's k-th pose (ids in order):
    ``t (n, d)``, ``R (n, d, d)``, the file's ``stamps`` of those poses (TUM; else the pose ids),
    and a scenario's ``edges`` (pose-id pairs; None from a trajectory file)."""

    t: np.ndarray
    R: np.ndarray
    stamps: np.ndarray
    edges: np.ndarray | None = None


def _planar(t: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x, y and the yaw ``ψ = atan2(R₂₁, R₁₁)`` of 3-D poses (z, roll and pitch are not compared)."""
    return t[:, :2].copy(), so2.exp(np.arctan2(R[:, 1, 0], R[:, 0, 0]))


def _rows_for(path: str, stamps: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Which row of a trajectory file is the truth of each pose ``ids[k]``: by id when every stamp
    is an integer and every id is among them (swarmpose's TUM files stamp poses with their ids, and
    KITTI's are 0…n−1), else by order when the counts agree."""
    integral = bool(np.all(stamps == np.round(stamps)))
    if integral and len(np.unique(stamps)) == len(stamps):
        order = np.argsort(stamps, kind="stable")
        at = np.clip(np.searchsorted(stamps[order], ids), 0, len(stamps) - 1)
        if np.array_equal(stamps[order][at], ids):
            return order[at]
    if len(stamps) == len(ids):
        return np.arange(len(ids))
    raise InputError(path, None, f"{len(stamps)} poses for {len(ids)}: a truth file's poses are matched by id "
                                 "(stamps that are the pose ids) or else by order (as many poses, in id order)")


def truth_for_poses(path: str | Path, ids: np.ndarray, dimension: int) -> Truth:
    """The truth of poses ``ids`` (sorted) of a ``dimension``-D estimate, from a scenario JSON (its
    truth, by pose id) or a TUM / KITTI trajectory (matched by :func:`_rows_for`; a 2-D estimate is
    compared in x, y and yaw)."""
    path, ids = str(path), np.asarray(ids, dtype=np.int64)
    if Path(path).suffix.lower() == ".json":
        scenario = load_scenario(path)
        if scenario.truth_t is None or scenario.truth_R is None:
            raise InputError(path, None, "truth: the scenario has none")
        if scenario.dimension != dimension or ids.max(initial=-1) >= scenario.n or ids.min(initial=0) < 0:
            raise InputError(path, None, f"truth: a {scenario.dimension}-D scenario of {scenario.n} poses, not the "
                                         f"truth of these {dimension}-D poses (ids {ids.min()}…{ids.max()})")
        edges = np.asarray(scenario.edges, dtype=np.int64).reshape(-1, 2)
        return Truth(scenario.truth_t[ids], scenario.truth_R[ids], ids.astype(np.float64), edges)
    trajectory = read_trajectory(path)
    rows = _rows_for(path, trajectory.stamps, ids)
    t, R = trajectory.t[rows], trajectory.R[rows]
    if dimension == 2:
        t, R = _planar(t, R)
    return Truth(t, R, trajectory.stamps[rows])


def truth_for_graph(path: str | Path, graph: PoseGraph) -> Truth:
    """:func:`truth_for_poses` of ``graph``'s vertices (ids, or 0…n−1)."""
    ids = np.arange(graph.n) if graph.ids is None else np.asarray(graph.ids)
    return truth_for_poses(path, ids, graph.dimension)


def unless_diverged(errors: Callable[[], dict[str, Any] | None]) -> dict[str, Any] | None:
    """``errors()``, or None when a diverged team's estimates — finite, so the wire admitted them,
    but up to ~1e308 — overflow the alignment (its SVD does not converge on infinities): the
    observer must still write its report."""
    with np.errstate(all="ignore"):
        try:
            return errors()
        except np.linalg.LinAlgError:
            return None


def team_error_to_truth(judge: Judge, estimates: Mapping[int, Any]) -> dict[str, Any] | None:
    """Frame-free error of a team's estimates to the truth its judge knows (None without one, or
    when a diverged team's estimates overflow the alignment)."""
    truth = judge.truth()
    if truth is None:
        return None
    truth_t, truth_R, edges = truth

    def errors() -> dict[str, Any]:
        t, R = judge.poses(estimates)
        return pose_error_to_truth(truth_t, truth_R, t, R, edges, judge.graph)

    return unless_diverged(errors)
