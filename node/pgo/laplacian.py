"""Weighted reduced-Laplacian least squares: the linear core of RS (21)/(22) and positions (13).

For weights w_k on measurements ``i_k → j_k`` and a set F of poses held at known values
``x_F``, the least-squares problem ``min Σ_k w_k‖x_j − x_i − c_k‖²`` over the free poses has the
normal equations ``(A_fᵀWA_f)·x_f = A_fᵀW(c − A_F x_F)`` with A the directed incidence matrix
(−1 at i_k, +1 at j_k).  ``A_fᵀWA_f`` is the weighted Laplacian with the rows and columns of F
removed — the reduced Laplacian of the paper when F is the anchor {v_0} — and positive definite
for a connected graph (Remark 1); it is factorised once and reused for every right-hand side.
"""

from __future__ import annotations

import copy

import numpy as np
import scipy.sparse as sp

from swarmpose.pgo.linalg import SparseCholesky
from swarmpose.pgo.linearise import BlockSystem
from swarmpose.pgo.pattern import PosePattern


class LaplacianSystem:
    """Factorised ``A_fᵀWA_f`` for weights ``w`` and a boolean mask ``free`` of the n poses.

    Built on the graph's :class:`~swarmpose.pgo.pattern.PosePattern` (``pattern``, when the caller
    has it): with one scalar unknown a pose and ``J_k = [−1, 1]``, ``A_fᵀWA_f = Σ_k w_kJ_kᵀJ_k`` and
    ``A_fᵀWc = Σ_k J_kᵀw_kc_k`` are :class:`~swarmpose.pgo.linearise.BlockSystem` sums.
    :meth:`reweighted` gives the system of other weights on the same analysis.
    """

    def __init__(self, n: int, i: np.ndarray, j: np.ndarray, weights: np.ndarray, free: np.ndarray,
                 pattern: PosePattern | None = None) -> None:
        self.free = np.asarray(free, dtype=bool)
        self._system = BlockSystem(n, i, j, self.free, 1, pattern)
        self._i, self._j = np.asarray(i), np.asarray(j)
        self._weigh(weights, None)

    def _weigh(self, weights: np.ndarray, shared: SparseCholesky | None) -> None:
        """Set the weights: ``w_kJ_k``, the matrix's values and their factorisation (on ``shared``'s analysis)."""
        w = np.asarray(weights, dtype=np.float64)
        self._wJ = w[:, None] * np.array([-1.0, 1.0])  # w_k·J_k, (m, 2)
        self._data = self._system.sum_blocks(self._gram_blocks(w))
        if shared is None:
            self.factor = SparseCholesky.from_elements(*self._system.elements, self._system.size, self._data, auto=True)
        else:
            self.factor = shared.sharing(self._data)

    def reweighted(self, weights: np.ndarray) -> LaplacianSystem:
        """The system of the same graph and free set with ``weights`` (κ for τ), sharing this one's
        pattern and symbolic analysis (:meth:`SparseCholesky.sharing
        <swarmpose.pgo.linalg.SparseCholesky.sharing>`): its pattern is the same, only the values differ."""
        other = copy.copy(self)
        other._weigh(weights, self.factor)
        return other

    @property
    def matrix(self) -> sp.csr_matrix:
        """``A_fᵀWA_f`` (CSR; with scalar blocks the block values are in CSR order)."""
        return self._system.csr(self._data)

    @staticmethod
    def _gram_blocks(w: np.ndarray) -> np.ndarray:
        """``w_kJ_kᵀJ_k = w_k·[[1, −1], [−1, 1]]`` for every measurement, ``(m, 2, 2)``."""
        return w[:, None, None] * np.array([[1.0, -1.0], [-1.0, 1.0]])

    def gram(self, weights: np.ndarray) -> sp.csr_matrix:
        """``A_fᵀ·diag(weights)·A_f`` with this system's incidence (e.g. ``AᵀΩ²A`` of (46))."""
        return self._system.csr(self._system.sum_hessian(self._gram_blocks(np.asarray(weights, dtype=np.float64))))

    def solve(self, c: np.ndarray, x: np.ndarray | None = None) -> np.ndarray:
        """Least-squares values of the free poses, ``(n_free, k)``, for targets ``c`` ``(m, k)``.

        ``x`` ``(n, k)`` holds the values of the fixed poses (rows of free poses are ignored);
        ``None`` means they are zero (the increments of RS, whose anchor does not move).
        """
        c = np.asarray(c, dtype=np.float64)
        if x is not None:
            x = np.asarray(x, dtype=np.float64)
            fixed = np.where(self.free.reshape((-1,) + (1,) * (x.ndim - 1)), 0.0, x)
            c = c - (fixed[self._j] - fixed[self._i])  # c − A_F·x_F
        gk = self._wJ[:, :, None] * c[:, None, :] if c.ndim == 2 else self._wJ * c[:, None]
        return self.factor.solve(self._system.sum_gradient(gk))
