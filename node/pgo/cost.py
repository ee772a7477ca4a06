"""The PGO objectives, vectorised over measurements.

* :func:`sesync_cost` — the cost every result is reported in (SE-Sync / the paper's eq. (10)
  with λ_k = τ_k, ω_k = κ_k)::

      f = Σ_k κ_k‖R_j − R_i R̃_k‖²_F + τ_k‖t_j − t_i − R_i t̃_k‖².

* :func:`full_cost` — the Appendix A objective (61) with the files' own information matrices,
  ``F = Σ_k e_kᵀ I_k e_k``.  To make it independent of the global frame, the errors are taken in
  the measurement frame ``C_k = R_i R̃_k`` like g2o's: ``e_k = [C_kᵀ(t_j − t_i − R_i t̃_k);
  c·s(C_kᵀR_j)]`` — the paper's global-frame errors (62) rotated by ``C_kᵀ`` — with ``c = ½`` in
  3-D (g2o's information is on the quaternion vector, ≈ ½·s(·)) and ``c = 1`` in 2-D (on the angle).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from swarmpose.geometry.rotation import s_vector
from swarmpose.problem.graph import PoseGraph

# Information objectives the solvers accept.
ISOTROPIC, FULL = "isotropic", "full"


class CostParts(NamedTuple):
    """An objective value and its parts (``cross``: the rotation–translation terms of F; 0 for f)."""

    total: float
    rotation: float
    translation: float
    cross: float = 0.0


def measurement_frames(graph: PoseGraph, R: np.ndarray) -> np.ndarray:
    """``C_k = R_{i_k}·R̃_k`` for every measurement: where R_j should be."""
    return R[graph.i] @ graph.R


def translation_residuals(graph: PoseGraph, t: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``t_j − t_i − R_i t̃_k`` (global frame), ``(m, d)``."""
    return t[graph.j] - t[graph.i] - np.einsum("kab,kb->ka", R[graph.i], graph.t)


def sesync_cost(graph: PoseGraph, t: np.ndarray, R: np.ndarray) -> CostParts:
    """f of the module docstring and its rotation and translation parts."""
    return sesync_parts(graph, R[graph.j] - measurement_frames(graph, R), translation_residuals(graph, t, R))


def sesync_parts(graph: PoseGraph, rot_res: np.ndarray, tr_res: np.ndarray) -> CostParts:
    """f from its residuals ``R_j − R_iR̃_k`` ``(m, d, d)`` and ``t_j − t_i − R_it̃_k`` ``(m, d)``."""
    rotation = float(np.dot(graph.kappa, np.einsum("kab,kab->k", rot_res, rot_res)))
    translation = float(np.dot(graph.tau, np.einsum("ka,ka->k", tr_res, tr_res)))
    return CostParts(rotation + translation, rotation, translation)


def rotation_error_scale(d: int) -> float:
    """c of the module docstring: ½ in 3-D (quaternion vector ≈ ½·s), 1 in 2-D (angle ≈ s)."""
    return 0.5 if d == 3 else 1.0


def full_residuals(graph: PoseGraph, t: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The errors e_k of :func:`full_cost`, ``(m, d + r)`` in g2o's order (translation first)."""
    C = measurement_frames(graph, R)
    Ct = np.swapaxes(C, -1, -2)
    e_t = np.einsum("kab,kb->ka", Ct, translation_residuals(graph, t, R))
    e_r = rotation_error_scale(graph.dimension) * s_vector(Ct @ R[graph.j])
    return np.concatenate([e_t, e_r], axis=1)


def full_cost(graph: PoseGraph, t: np.ndarray, R: np.ndarray) -> CostParts:
    """F of the module docstring (needs ``graph.information``), split into its blocks."""
    if graph.information is None:
        raise ValueError("the full-information objective needs information matrices")
    d = graph.dimension
    e = full_residuals(graph, t, R)
    info = graph.information
    et, er = e[:, :d], e[:, d:]
    translation = float(np.einsum("ka,kab,kb->", et, info[:, :d, :d], et))
    rotation = float(np.einsum("ka,kab,kb->", er, info[:, d:, d:], er))
    cross = float(2.0 * np.einsum("ka,kab,kb->", et, info[:, :d, d:], er))
    return CostParts(translation + rotation + cross, rotation, translation, cross)


def objective(graph: PoseGraph, t: np.ndarray, R: np.ndarray, information: str = ISOTROPIC) -> CostParts:
    """The objective the solver minimises: f (``isotropic``) or F (``full``)."""
    return full_cost(graph, t, R) if information == FULL else sesync_cost(graph, t, R)
