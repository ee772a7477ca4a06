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

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BlockMaps:
    """The pattern with each entry a ``block × block`` block: its CSR structure and the index maps
    that sum per-measurement blocks into it with one ``np.bincount``.

    ``order[p]`` is the element of the flattened ``(entries, b, b)`` block values (row-major in a
    block) at CSR position p.  ``scatter`` sends element ``(k, p, a, q, c)`` of per-measurement
    products ``(m, 2b, 2b)`` on ``[x_i, x_j]`` (p, q ∈ {i, j}) to element (a, c) of the block of
    (p, q) in that flattened array, or to the spare index ``entries·b²`` when p or q is fixed;
    ``gradient_scatter`` sends element ``(k, p, a)`` of ``(m, 2b)`` to unknown a of end p, or to
    the spare index ``size``.
    """

    block: int
    size: int
    indptr: np.ndarray
    indices: np.ndarray
    order: np.ndarray
    scatter: np.ndarray
    gradient_scatter: np.ndarray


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
        self._blocks: dict[int, BlockMaps] = {}

    def blocks(self, block: int) -> BlockMaps:
        """The :class:`BlockMaps` for ``block``, computed on first use and kept (the Laplacians of
        one solve share block 1)."""
        if block not in self._blocks:
            self._blocks[block] = self._expand(block)
        return self._blocks[block]

    def _expand(self, b: int) -> BlockMaps:
        bb, m = b * b, self.ci.size
        length = np.diff(self.indptr)
        # Element (a, c) of the block of entry e = (r, ·), the k-th of row r: block row r fills rows
        # r·b … r·b + b − 1, each b·length[r] long, so it sits at b²·indptr[r] + a·b·length[r] + k·b + c.
        start = (bb * self.indptr[self.row] + (np.arange(self.entries) - self.indptr[self.row]) * b)[:, None, None]
        a, c = np.arange(b)[:, None], np.arange(b)[None, :]
        where = (start + a * b * length[self.row][:, None, None] + c).ravel()
        order = np.empty(self.entries * bb, dtype=np.int64)
        order[where] = np.arange(self.entries * bb)
        indices = np.empty(self.entries * bb, dtype=np.int64)
        indices[where] = np.broadcast_to(self.col[:, None, None] * b + c, (self.entries, b, b)).ravel()
        row_start = bb * self.indptr[:-1, None] + a.T * b * length[:, None]
        indptr = np.append(row_start.ravel(), self.entries * bb)
        target = np.full((m, 4), self.entries, dtype=np.int64)
        target[self.keep] = self.slot
        inner = (a * b + c).reshape(1, 1, b, 1, b)
        scatter = (target.reshape(m, 2, 1, 2, 1) * bb + inner).ravel()
        ends = np.stack([self.ci, self.cj], axis=1)[:, :, None]
        gradient = np.where(ends >= 0, ends * b + np.arange(b), self.size * b).ravel()
        return BlockMaps(b, self.size * b, indptr, indices, order, scatter, gradient)
