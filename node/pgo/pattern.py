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

import functools

import numpy as np


class BlockMaps:
    """The pattern with each entry a ``block × block`` block: the index maps that sum per-measurement
    blocks into it with one ``np.bincount``, the coordinates of its elements and its CSR structure.

    The *block values* are the flattened ``(entries, b, b)`` array of the blocks (row-major in a
    block).  ``scatter`` sends element ``(k, p, a, q, c)`` of per-measurement products
    ``(m, 2b, 2b)`` on ``[x_i, x_j]`` (p, q ∈ {i, j}) to element (a, c) of the block of (p, q) in
    the block values, or to the spare index ``entries·b²`` when p or q is fixed;
    ``gradient_scatter`` sends element ``(k, p, a)`` of ``(m, 2b)`` to unknown a of end p, or to
    the spare index ``size``.  :attr:`elements` are the row and column of every block value (what a
    factorisation needs, :meth:`SparseCholesky.from_elements
    <swarmpose.pgo.linalg.SparseCholesky.from_elements>`); :attr:`csr` the CSR structure and
    ``order``, the block value at each CSR position (for scipy matrices).  Both are computed on
    first use: a solve factorises block values and never needs the CSR form.
    """

    def __init__(self, pattern: PosePattern, block: int, scatter: np.ndarray, gradient_scatter: np.ndarray) -> None:
        self.block = block
        self.size = pattern.size * block
        self.scatter = scatter
        self.gradient_scatter = gradient_scatter
        self._pattern = pattern
        self._gradients = {1: gradient_scatter}

    def gradient_scatter_of(self, q: int) -> np.ndarray:
        """``gradient_scatter`` for q right-hand sides ``(m, 2b, q)``: element ``(k, p, a, s)`` to column s
        of unknown a of end p (spare row ``size``); kept, since RS and the positions solve every iteration."""
        if q not in self._gradients:
            self._gradients[q] = (self.gradient_scatter[:, None] * q + np.arange(q)).ravel()
        return self._gradients[q]

    @functools.cached_property
    def elements(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, cols)`` of the block values: element (a, c) of entry (u, v) is ``(u·b + a, v·b + c)``."""
        b, p = self.block, self._pattern
        if b == 1:
            return p.row, p.col
        a = np.arange(b)
        rows = (p.row[:, None] * b + a)[:, :, None]
        cols = (p.col[:, None] * b + a)[:, None, :]
        shape = (p.entries, b, b)
        return np.broadcast_to(rows, shape).ravel(), np.broadcast_to(cols, shape).ravel()

    @functools.cached_property
    def csr(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(indptr, indices, order)``: the CSR structure and the block value at each CSR position."""
        b, p = self.block, self._pattern
        if b == 1:
            return p.indptr, p.col, np.arange(p.entries)
        bb = b * b
        length = np.diff(p.indptr)
        # Element (a, c) of the block of entry e = (r, ·), the k-th of row r: block row r fills rows
        # r·b … r·b + b − 1, each b·length[r] long, so it sits at b²·indptr[r] + a·b·length[r] + k·b + c.
        first = p.indptr[p.row]
        start = (bb * first + (np.arange(p.entries) - first) * b)[:, None, None]
        a, c = np.arange(b)[:, None], np.arange(b)[None, :]
        where = (start + a * b * length[p.row][:, None, None] + c).ravel()
        order = np.empty(p.entries * bb, dtype=np.int64)
        order[where] = np.arange(p.entries * bb)
        indices = np.empty(p.entries * bb, dtype=np.int64)
        indices[where] = np.broadcast_to(p.col[:, None, None] * b + c, (p.entries, b, b)).ravel()
        row_start = bb * p.indptr[:-1, None] + a.T * b * length[:, None]
        return np.append(row_start.ravel(), p.entries * bb), indices, order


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
        # Entry of (i_k, i_k), (i_k, j_k), (j_k, i_k), (j_k, j_k), or the spare index ``entries``.
        self._target = np.full((self.ci.size, 4), self.entries, dtype=np.int64)
        self._target[self.keep] = self.slot
        self._ends = np.stack([self.ci, self.cj], axis=1)
        self._blocks: dict[int, BlockMaps] = {}

    def blocks(self, block: int) -> BlockMaps:
        """The :class:`BlockMaps` for ``block``, computed on first use and kept (the Laplacians of
        one solve share block 1)."""
        if block not in self._blocks:
            self._blocks[block] = self._expand(block)
        return self._blocks[block]

    def _expand(self, b: int) -> BlockMaps:
        m = self.ci.size
        a = np.arange(b)
        inner = (a[:, None] * b + a).reshape(1, 1, b, 1, b)
        scatter = (self._target.reshape(m, 2, 1, 2, 1) * (b * b) + inner).ravel()
        ends = self._ends[:, :, None]
        gradient = np.where(ends >= 0, ends * b + a, self.size * b).ravel()
        return BlockMaps(self, b, scatter, gradient)
