"""Chordal initialisation (Martinec–Pajdla, the paper's baseline) and the positions of eq. (13).

Rotations: relax SO(d) to ℝ^{d×d} and solve the linear least-squares problem
``min Σ_k κ_k‖R_j − R_iR̃_k‖²_F`` with the anchored poses held at their rotations.  Written for
``X_v = R_vᵀ`` the residual is ``X_j − R̃_kᵀX_i``: each of the d columns of X (a row of R) is an
independent problem with the same normal matrix, so one sparse Cholesky factorisation serves d
right-hand sides.  Each d×d block is then projected onto SO(d) (SVD, det fixed).

Positions (13): for fixed rotations the translation part of f is linear least squares,
``P* = (AᵀΛA)⁻¹AᵀΛD`` with ``D_k = R_i t̃_k`` and Λ = diag(τ).
"""

from __future__ import annotations

import numpy as np

from swarmpose.geometry.rotation import project
from swarmpose.pgo.laplacian import LaplacianSystem
from swarmpose.pgo.linalg import SparseCholesky
from swarmpose.pgo.linearise import BlockSystem
from swarmpose.pgo.pattern import PosePattern
from swarmpose.problem.graph import PoseGraph


def chordal_rotations(graph: PoseGraph, R_fixed: np.ndarray, free: np.ndarray,
                      pattern: PosePattern | None = None) -> np.ndarray:
    """Chordal rotations ``(n, d, d)``; poses with ``free == False`` keep ``R_fixed``'s values.

    ``pattern`` is the graph's :class:`~swarmpose.pgo.pattern.PosePattern` for ``free``, when the caller has it.
    """
    d, m = graph.dimension, graph.m
    free = np.asarray(free, dtype=bool)
    Rt = np.swapaxes(graph.R, 1, 2)
    jacobian = np.concatenate([-Rt, np.broadcast_to(np.eye(d), (m, d, d))], axis=2)  # ∂/∂[X_i, X_j]
    weight = graph.kappa[:, None, None] * np.eye(d)
    system = BlockSystem(graph.n, graph.i, graph.j, free, d, pattern)
    WJ = weight @ jacobian
    H = system.sum_blocks(np.swapaxes(jacobian, 1, 2) @ WJ)
    # Residual at X_free = 0: the fixed ends' terms, −R̃ᵀX_i and X_j (each (d, d), columns = RHS).
    X_fixed = np.where(free[:, None, None], 0.0, np.swapaxes(np.asarray(R_fixed, dtype=np.float64), 1, 2))
    residual = X_fixed[graph.j] - Rt @ X_fixed[graph.i]
    g = system.sum_gradient(np.swapaxes(WJ, 1, 2) @ residual)
    X = -SparseCholesky.from_elements(*system.elements, system.size, H, auto=True).solve(g)
    R = np.array(R_fixed, dtype=np.float64, copy=True)
    R[free] = np.swapaxes(X.reshape(-1, d, d), 1, 2)
    R[free] = project(R[free])
    return R


def positions(graph: PoseGraph, R: np.ndarray, t_fixed: np.ndarray, free: np.ndarray,
              system: LaplacianSystem | None = None) -> np.ndarray:
    """Optimal positions (13) for rotations ``R``; fixed poses keep ``t_fixed``'s values.

    ``system`` is the factorised τ-weighted reduced Laplacian, when the caller already has it.
    """
    free = np.asarray(free, dtype=bool)
    if system is None:
        system = LaplacianSystem(graph.n, graph.i, graph.j, graph.tau, free)
    D = np.einsum("kab,kb->ka", R[graph.i], graph.t)
    t = np.array(t_fixed, dtype=np.float64, copy=True)
    t[free] = system.solve(D, t_fixed)
    return t
