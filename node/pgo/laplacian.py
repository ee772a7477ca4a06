"""Weighted reduced-Laplacian least squares: the linear core of RS (21)/(22) and positions (13).

For weights w_k on measurements ``i_k → j_k`` and a set F of poses held at known values
``x_F``, the least-squares problem ``min Σ_k w_k‖x_j − x_i − c_k‖²`` over the free poses has the
normal equations ``(A_fᵀWA_f)·x_f = A_fᵀW(c − A_F x_F)`` with A the directed incidence matrix
(−1 at i_k, +1 at j_k).  ``A_fᵀWA_f`` is the weighted Laplacian with the rows and columns of F
removed — the reduced Laplacian of the paper when F is the anchor {v_0} — and positive definite
for a connected graph (Remark 1); it is factorised once and reused for every right-hand side.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from swarmpose.pgo.linalg import SparseCholesky
from swarmpose.problem.graph import incidence


class LaplacianSystem:
    """Factorised ``A_fᵀWA_f`` for weights ``w`` and a boolean mask ``free`` of the n poses."""

    def __init__(self, n: int, i: np.ndarray, j: np.ndarray, weights: np.ndarray, free: np.ndarray) -> None:
        self.free = np.asarray(free, dtype=bool)
        A = incidence(n, i, j, anchor=None).tocsc()
        self._A_free = A[:, self.free].tocsr()
        self._A_fixed = A[:, ~self.free].tocsr()
        self._weights = np.asarray(weights, dtype=np.float64)
        self._At_W = (self._A_free.T @ sp.diags(self._weights)).tocsr()
        self.matrix = (self._At_W @ self._A_free).tocsc()
        self.factor = SparseCholesky(self.matrix)

    def gram(self, weights: np.ndarray) -> sp.csr_matrix:
        """``A_fᵀ·diag(weights)·A_f`` with this system's incidence (e.g. ``AᵀΩ²A`` of (46))."""
        return (self._A_free.T @ sp.diags(np.asarray(weights, dtype=np.float64)) @ self._A_free).tocsr()

    def solve(self, c: np.ndarray, x: np.ndarray | None = None) -> np.ndarray:
        """Least-squares values of the free poses, ``(n_free, k)``, for targets ``c`` ``(m, k)``.

        ``x`` ``(n, k)`` holds the values of the fixed poses (rows of free poses are ignored);
        ``None`` means they are zero (the increments of RS, whose anchor does not move).
        """
        c = np.asarray(c, dtype=np.float64)
        if x is not None:
            c = c - self._A_fixed @ np.asarray(x, dtype=np.float64)[~self.free]
        return self.factor.solve(self._At_W @ c)
