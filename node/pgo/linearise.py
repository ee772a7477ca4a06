"""The PS linearisation (52)–(56) and its Appendix A form (62), assembled on a subset of poses.

Per pose v the unknowns are ``x_v = [Δp_v (d); δ_v (r)]``: a translation increment and the
rotation vector of the left update ``R_v ← Ψ(δ_v)·R_v`` (eq. (14)).  Each measurement k
contributes a residual ``r_k`` (``b = d + r`` rows), its Jacobian ``J_k = ∂r_k/∂[x_i, x_j]`` and a
weight ``W_k``; one Gauss–Newton step minimises ``Σ_k (r_k + J_k x)ᵀ W_k (r_k + J_k x)``.

*Isotropic* (the SE-Sync cost f, eqs. (52)/(53)): with ``Q_k = R_i R̃_k R_jᵀ`` and a lever arm ``a_k``,

    r_k = [t_j − t_i − R_i t̃_k ; −s(Q_k)],   J_k = [[−I, [a_k]×, I, 0], [0, −I, 0, I]],
    W_k = diag(τ_k·I_d, 2κ_k·I_r).

The rotation rows are the exact Gauss–Newton model of κ‖R_j − R_iR̃_k‖²_F: ``‖R_j − R_iR̃_k‖_F =
‖Ψ_iᵀΨ_j − Q_k‖_F``, ``Ψ_iᵀΨ_j = I + [δ_j − δ_i]× + O(δ²)``, and by Proposition 1
``‖[w]× − (Q − I)‖²_F = 2‖w − s(Q)‖² + ‖Sym(Q) − I‖²`` whose second term does not depend on δ —
hence the factor 2 on κ (λ_k = τ_k, ω_k = κ_k in the paper's notation).

The lever arm.  (52) as printed linearises the rewritten translation term ‖p_j − p_i − R_i d_ij‖
and gets ``a_k = R̂_i t̃_k`` (:data:`LEVER_MEASUREMENT`).  Linearising the paper's own form (10),
``‖d_ij − R_iᵀ(p_j − p_i)‖`` — the same value — gives ``a_k = t̂_j − t̂_i`` instead
(:data:`LEVER_ESTIMATE`, the default).  Both give the exact gradient of f (they differ by
``[r_k]×ᵀ·τ·r_k = 0``), but only the second is exactly invariant to a rigid motion of a subgraph
(``Δp = [δ]×t``, same δ everywhere: ``[δ]×(t_j − t_i) + [t_j − t_i]×δ = 0``), so the soft, nearly
rigid modes of long trajectories get the right curvature: measured from RS, PS takes 3–4
iterations on every shared dataset with it and 5–37 with (52) as printed (torus: 37 → 4).

*Full information* (Appendix A): the errors of :func:`swarmpose.pgo.cost.full_residuals` with
``W_k = I_k`` and their exact Jacobians (``C = R_iR̃_k``, ``E = CᵀR_j``, c of that module)::

    ∂e_t/∂[Δp_i, δ_i, Δp_j] = [−Cᵀ, Cᵀ[t_j − t_i]×, Cᵀ],   ∂e_r/∂[δ_i, δ_j] = c·N(E)·Cᵀ·[−I, I].

(62) writes ``[R̂_i d_ij]×`` and ``N = I``; with a non-isotropic ``I_k`` that is not even F's
gradient, so only the estimate lever arm is accepted here.

:class:`BlockSystem` sums ``J_kᵀW_kJ_k`` and ``J_kᵀW_kr_k`` into a sparse system over the *free*
poses only — the other poses stay at their value — so a distributed agent can solve the PS step
of its own poses with its neighbours fixed by building one on its edges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from swarmpose.geometry.rotation import cross, rotate_vector_frame, rotation_dim, s_vector, skew_jacobian
from swarmpose.pgo.cost import FULL, full_residuals, measurement_frames, rotation_error_scale, translation_residuals
from swarmpose.pgo.pattern import PosePattern
from swarmpose.problem.graph import PoseGraph

# Lever arms of the δ_i columns of the translation rows (module docstring).
LEVER_ESTIMATE, LEVER_MEASUREMENT = "estimate", "measurement"


@dataclass(frozen=True)
class Linearisation:
    """Per-measurement residuals ``(m, b)``, Jacobians ``(m, b, 2b)`` (columns ``[x_i, x_j]``) and
    weights ``(m, b, b)`` at one estimate; b = d + r, ``x_v = [Δp_v; δ_v]``."""

    residual: np.ndarray
    jacobian: np.ndarray
    weight: np.ndarray


def linearise(
    graph: PoseGraph, t: np.ndarray, R: np.ndarray, information: str, lever: str = LEVER_ESTIMATE
) -> Linearisation:
    """The linearisation of the module docstring at ``(t, R)`` (``information``: isotropic | full)."""
    d, r = graph.dimension, rotation_dim(graph.dimension)
    b, m = d + r, graph.m
    eye_d = np.broadcast_to(np.eye(d), (m, d, d))
    eye_r = np.broadcast_to(np.eye(r), (m, r, r))
    J = np.zeros((m, b, 2 * b))
    if information == FULL and lever != LEVER_ESTIMATE:
        raise ValueError("the full-information errors are only linearised with the estimate lever arm")
    if lever == LEVER_ESTIMATE:
        arm = t[graph.j] - t[graph.i]
    else:
        arm = np.einsum("kab,kb->ka", R[graph.i], graph.t)
    if information == FULL:
        C = measurement_frames(graph, R)
        Ct = np.swapaxes(C, -1, -2)
        residual = full_residuals(graph, t, R)
        J[:, :d, :d] = -Ct
        J[:, :d, d:b] = Ct @ cross(arm)
        J[:, :d, b : b + d] = Ct
        Jr = rotation_error_scale(d) * skew_jacobian(Ct @ R[graph.j]) @ rotate_vector_frame(C)
        J[:, d:, d:b] = -Jr
        J[:, d:, b + d :] = Jr
        weight = np.asarray(graph.information, dtype=np.float64)
    else:
        Q = measurement_frames(graph, R) @ np.swapaxes(R[graph.j], -1, -2)
        residual = np.concatenate([translation_residuals(graph, t, R), -s_vector(Q)], axis=1)
        J[:, :d, :d] = -eye_d
        J[:, :d, d:b] = cross(arm)
        J[:, :d, b : b + d] = eye_d
        J[:, d:, d:b] = -eye_r
        J[:, d:, b + d :] = eye_r
        w = np.concatenate([np.repeat(graph.tau[:, None], d, 1), np.repeat(2.0 * graph.kappa[:, None], r, 1)], 1)
        weight = w[:, :, None] * np.eye(b)
    return Linearisation(residual, J, weight)


class BlockSystem:
    """The sparsity pattern of the Gauss–Newton normal equations over a subset of free poses.

    Built once per graph and free set (the pattern does not change between iterations); each
    :meth:`assemble` then only sums block values with ``np.bincount`` — no loop over edges.
    Unknowns are ordered pose-major over the free poses: ``[x_{f_0}, x_{f_1}, …]``.  ``pattern``
    is the graph's :class:`~swarmpose.pgo.pattern.PosePattern` for the same free set, when the
    caller has it (one solve shares it between its systems); each of its entries becomes a
    ``block × block`` block here.  :meth:`sum_blocks` gives a matrix as its block values, whose
    coordinates are ``elements`` (for :meth:`SparseCholesky.from_elements
    <swarmpose.pgo.linalg.SparseCholesky.from_elements>`); :meth:`sum_hessian` as CSR values, on the
    structure ``indptr``/``indices`` (both triangles), for scipy matrices.
    """

    def __init__(self, n: int, i: np.ndarray, j: np.ndarray, free: np.ndarray, block: int,
                 pattern: PosePattern | None = None) -> None:
        self.pattern = PosePattern(n, i, j, free) if pattern is None else pattern
        self._maps = self.pattern.blocks(block)
        self.block = block
        self.free = self.pattern.free
        self.column = self.pattern.column
        self.size = self._maps.size

    @property
    def elements(self) -> tuple[np.ndarray, np.ndarray]:
        """Row and column of each block value (:meth:`sum_blocks`)."""
        return self._maps.elements

    @property
    def indptr(self) -> np.ndarray:
        """CSR row pointers of the matrices of :meth:`sum_hessian`."""
        return self._maps.csr[0]

    @property
    def indices(self) -> np.ndarray:
        """CSR column indices of the matrices of :meth:`sum_hessian`."""
        return self._maps.csr[1]

    def hessian(self, jacobian: np.ndarray, weight: np.ndarray) -> sp.csr_matrix:
        """``H = Σ_k J_kᵀW_kJ_k`` over the free poses (symmetric, CSR); J ``(m, b', 2b)``."""
        return self.csr(self.sum_hessian(np.swapaxes(jacobian, 1, 2) @ (weight @ jacobian)))

    def gradient(self, jacobian: np.ndarray, weight: np.ndarray, residual: np.ndarray) -> np.ndarray:
        """``g = Σ_k J_kᵀW_kr_k`` over the free poses: ``(size,)``, or ``(size, q)`` for
        ``residual`` of shape ``(m, b', q)`` (q right-hand sides)."""
        return self._gradient(weight @ jacobian, residual)

    def assemble(self, lin: Linearisation) -> tuple[sp.csr_matrix, np.ndarray]:
        """The Gauss–Newton normal equations ``(H, g)`` of a linearisation; the step is ``−H⁻¹g``."""
        H, g = self.assemble_blocks(lin)
        return self.blocks_csr(H), g

    def assemble_blocks(self, lin: Linearisation) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`assemble` with H as its block values (:meth:`sum_blocks`)."""
        WJ = lin.weight @ lin.jacobian
        return self.sum_blocks(np.swapaxes(lin.jacobian, 1, 2) @ WJ), self._gradient(WJ, lin.residual)

    def csr(self, data: np.ndarray) -> sp.csr_matrix:
        """The matrix of this pattern with CSR values ``data``."""
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.size, self.size))

    def blocks_csr(self, values: np.ndarray) -> sp.csr_matrix:
        """The matrix of this pattern with block values ``values`` (:meth:`sum_blocks`)."""
        return self.csr(values[self._maps.csr[2]])

    def sum_blocks(self, Hk: np.ndarray) -> np.ndarray:
        """The block values of ``H = Σ_k H_k`` over the free poses (at :attr:`elements`), from
        per-measurement ``H_k`` ``(m, 2b, 2b)`` on ``[x_i, x_j]``."""
        bins = self.pattern.entries * self.block * self.block
        return np.bincount(self._maps.scatter, weights=Hk.ravel(), minlength=bins + 1)[:bins]

    def sum_hessian(self, Hk: np.ndarray) -> np.ndarray:
        """The CSR values of ``H = Σ_k H_k`` (:meth:`sum_blocks` in CSR order)."""
        return self.sum_blocks(Hk)[self._maps.csr[2]]

    def sum_gradient(self, gk: np.ndarray) -> np.ndarray:
        """``g = Σ_k g_k`` over the free poses from per-measurement ``g_k`` ``(m, 2b)`` → ``(size,)``,
        or ``(m, 2b, q)`` → ``(size, q)``."""
        q = gk.shape[2] if gk.ndim == 3 else 1
        scatter = self._maps.gradient_scatter_of(q)
        g = np.bincount(scatter, weights=gk.ravel(), minlength=(self.size + 1) * q)[: self.size * q]
        return g.reshape(self.size, q) if gk.ndim == 3 else g

    def _gradient(self, WJ: np.ndarray, residual: np.ndarray) -> np.ndarray:
        res = residual if residual.ndim == 3 else residual[:, :, None]
        gk = np.swapaxes(WJ, 1, 2) @ res  # (m, 2b, q)
        return self.sum_gradient(gk if residual.ndim == 3 else gk[:, :, 0])
