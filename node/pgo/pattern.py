"""The sparsity pattern shared by every linear system of one solve, computed once.

All the solvers' normal matrices — the reduced Laplacians ``A_fᵀWA_f`` of (13) and (21), the
chordal system and the PS system (56) — have the pattern of the reduced Laplacian over the free
poses: entry (u, v) is non-zero when u = v or when a measurement joins u and v.  The Laplacians
have scalar entries, the chordal and PS matrices d×d and b×b blocks in place of each entry.  So
one :class:`PosePattern` of the graph serves them all (:class:`swarmpose.pgo.linearise.BlockSystem`
expands it to blocks): at small sizes building the patterns with scipy.sparse again for each
system cost more than the solves (``docs/solvers.md``, "Small graphs").
"""

from __future__ import annotations

import numpy as np


class PosePattern:
    """The scalar pattern of the reduced Laplacian of ``i → j`` over the poses with ``free``.

    Entries are numbered in CSR order (rows, then columns, ascending) over the free poses,
    numbered in pose order; both triangles and the diagonal are stored.  For measurement k the
    entries (i_k, i_k), (i_k, j_k), (j_k, i_k), (j_k, j_k) — those with both ends free — are
    ``slot[keep[k]]`` in that order (``keep`` ``(m, 4)``).
    """

    def __init__(self, n: int, i: np.ndarray, j: np.ndarray, free: np.ndarray) -> None:
        free = np.asarray(free, dtype=bool)
        self.n = n
        self.free = np.flatnonzero(free)
        self.size = self.free.size
        self.column = np.full(n, -1, dtype=np.int64)
        self.column[self.free] = np.arange(self.size)
        self.ci, self.cj = self.column[i], self.column[j]
        rows = np.stack([self.ci, self.ci, self.cj, self.cj], axis=1)
        cols = np.stack([self.ci, self.cj, self.ci, self.cj], axis=1)
        self.keep = (rows >= 0) & (cols >= 0)
        unique, self.slot = np.unique(rows[self.keep] * self.size + cols[self.keep], return_inverse=True)
        self.entries = unique.size
        self.row, self.col = unique // self.size, unique % self.size
        self.indptr = np.searchsorted(self.row, np.arange(self.size + 1))
