"""Errors of an estimate to ground truth, frame-free (the estimate lives in an arbitrary frame)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from swarmpose.consensus.consistency import fuse_graph
from swarmpose.geometry import rotation
from swarmpose.problem.graph import PoseGraph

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
