"""Sparse Cholesky factorisation of symmetric positive definite systems: CHOLMOD via cvxopt.

Every solver here reduces to SPD normal equations: reduced Laplacians (RS (21)–(22), positions
(13), ā (46)/(47)), the chordal system, and the PS system (56).  The PS pattern is fixed over
the iterations, so its symbolic analysis (fill-reducing ordering, supernodes) is done once and
only the numeric factorisation is repeated.  The factorisation is CHOLMOD's supernodal LLᵀ (BLAS-3
kernels on dense supernodes, cvxopt's default) or, with ``auto=True``, whichever of it and the
simplicial LDLᵀ CHOLMOD's analysis picks (``CHOLMOD_AUTO``: supernodal when the factorisation does at
least 40 flops per factor entry): the reduced Laplacians and the systems of small 2-D graphs are too
sparse for supernodes to pay, and the centralized solvers, whose systems are positive definite by
construction, let CHOLMOD choose.  ``docs/solvers.md`` has the measurements behind that and behind
the choice of CHOLMOD (cvxopt's wheel) over cholespy, SuperLU, QDLDL and PARDISO.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from contextlib import contextmanager

import cvxopt
import cvxopt.amd as amd
import cvxopt.cholmod as cholmod
import numpy as np
import scipy.sparse as sp

from swarmpose.errors import SwarmposeError

# cholmod.options["supernodal"]: CHOLMOD_AUTO and CHOLMOD_SUPERNODAL (cvxopt's default).
AUTO, SUPERNODAL = 1, 2


class NotPositiveDefiniteError(SwarmposeError):
    """The normal matrix is singular to working precision (e.g. a pose with no constraint)."""


@contextmanager
def _cholmod_options(**values: int) -> Iterator[None]:
    """cvxopt's CHOLMOD options (a module-wide dict) set to ``values`` for the calls inside, then restored."""
    saved = dict(cholmod.options)
    cholmod.options.update(values)
    try:
        yield
    finally:
        cholmod.options.clear()
        cholmod.options.update(saved)


class SparseCholesky:
    """``P·A·Pᵀ = L·Lᵀ`` of a sparse symmetric positive definite matrix, refactorisable.

    Only the upper triangle of ``A`` (as CSR) is read — the lower triangle of the same matrix in
    CHOLMOD's column-major view.  :meth:`refactor` takes a matrix with the same CSR structure
    (``indptr``/``indices``) and repeats the numeric factorisation only, reusing the ordering
    (CHOLMOD's AMD) and the supernodes; the values are copied into the existing CHOLMOD matrix
    through a permutation computed once, which avoids rebuilding it from triplets.
    :meth:`from_elements` takes the matrix's stored elements in any order (no scipy matrix), and
    :meth:`refactor_data` then values in that order;
    ``auto`` lets CHOLMOD choose a simplicial factorisation (module docstring).  :meth:`sharing`
    factorises other values of the same structure on the same analysis and storage.
    """

    def __init__(self, A: sp.spmatrix, auto: bool = False) -> None:
        A = sp.csr_matrix(A)
        self._analyse(np.repeat(np.arange(A.shape[0]), np.diff(A.indptr)), A.indices, A.shape[0], auto)
        self.refactor_data(A.data)

    @classmethod
    def from_elements(cls, rows: np.ndarray, cols: np.ndarray, n: int, data: np.ndarray,
                      auto: bool = False) -> SparseCholesky:
        """The factorisation of the symmetric n×n matrix whose stored elements (both triangles, each
        once, any order) are ``(rows[k], cols[k]) = data[k]``; :meth:`refactor_data` then takes
        values in that order."""
        factor = cls.__new__(cls)
        factor._analyse(rows, cols, n, auto)
        return factor.refactor_data(data)

    def _analyse(self, rows: np.ndarray, cols: np.ndarray, n: int, auto: bool) -> None:
        """The CHOLMOD matrix of the upper triangle, the map from the values onto it, the symbolic analysis."""
        self.n = n
        upper = np.flatnonzero(cols >= rows)
        self._matrix = cvxopt.spmatrix(
            cvxopt.matrix(np.arange(1.0, upper.size + 1.0)),
            cvxopt.matrix(np.asarray(cols, dtype=np.int64)[upper]),
            cvxopt.matrix(np.asarray(rows, dtype=np.int64)[upper]),
            (n, n),
        )
        self._take = upper[np.array(self._matrix.V, dtype=np.int64).ravel() - 1]
        with _cholmod_options(supernodal=AUTO if auto else SUPERNODAL):
            self._factor = cholmod.symbolic(self._matrix)
        self._holder: list[SparseCholesky] = [self]  # whose values the CHOLMOD factor holds

    def sharing(self, data: np.ndarray) -> SparseCholesky:
        """The factorisation of the values ``data`` of this one's structure that shares its
        symbolic analysis and CHOLMOD storage (no second analysis: the τ- and κ-Laplacians of one
        solve).  The factor holds the values of whichever of the two was factorised last; the other
        repeats its numeric factorisation when it next solves, which gives the same factor again."""
        return copy.copy(self).refactor_data(data)

    def _numeric(self) -> None:
        try:
            cholmod.numeric(self._matrix, self._factor)
        except ArithmeticError:
            raise NotPositiveDefiniteError(
                "normal matrix is not positive definite (is every pose constrained?)"
            ) from None

    def refactor(self, A: sp.csr_matrix) -> SparseCholesky:
        """Numeric refactorisation of a matrix with the CSR structure given at construction."""
        return self.refactor_data(A.data)

    def refactor_data(self, data: np.ndarray) -> SparseCholesky:
        """Numeric (re)factorisation for the values ``data`` (CSR or element order, as at construction)."""
        self._values = cvxopt.matrix(np.asarray(data, dtype=np.float64)[self._take])
        self._load()
        return self

    def _load(self) -> None:
        """Numeric factorisation of this object's values into the (possibly shared) factor."""
        self._matrix.V = self._values
        self._numeric()
        self._holder[0] = self

    def solve(self, b: np.ndarray) -> np.ndarray:
        """``A⁻¹·b`` for ``(n,)`` or ``(n, k)`` right-hand sides."""
        if self._holder[0] is not self:
            self._load()
        b = np.asarray(b, dtype=np.float64)
        B = cvxopt.matrix(b.reshape(self.n, -1))
        cholmod.solve(self._factor, B)
        return np.array(B).reshape(b.shape)


def explicit_factor(A: sp.spmatrix) -> tuple[sp.csc_matrix, np.ndarray]:
    """The explicit lower factor G and permutation p with ``A[p][:, p] = G·Gᵀ`` (rows sorted).

    The AMD order is computed here and CHOLMOD's postordering is switched off for this call, so
    p is exactly the order used (CHOLMOD would otherwise postorder it without saying how).
    """
    A = sp.csr_matrix(A)
    n = A.shape[0]
    L = sp.tril(A, format="coo")
    M = cvxopt.spmatrix(
        cvxopt.matrix(L.data.astype(np.float64)),
        cvxopt.matrix(L.row.astype(np.int64)),
        cvxopt.matrix(L.col.astype(np.int64)),
        (n, n),
    )
    p = amd.order(M)
    try:
        with _cholmod_options(postorder=False):
            factor = cholmod.symbolic(M, p=p)
            cholmod.numeric(M, factor)
    except ArithmeticError:
        raise NotPositiveDefiniteError("matrix is not positive definite") from None
    colptr, rowind, values = (np.array(x).ravel() for x in cholmod.getfactor(factor).CCS)
    G = sp.csc_matrix((values, rowind.astype(np.int64), colptr.astype(np.int64)), shape=(n, n))
    G.sort_indices()
    return G, np.array(p, dtype=np.int64).ravel()


def inverse_diagonal(A: sp.spmatrix) -> np.ndarray:
    """``diag(A⁻¹)`` of a sparse SPD matrix, exactly, by selected inversion (Takahashi et al.).

    With ``A[p][:, p] = L·D·Lᵀ`` (L unit lower, from the Cholesky factor) the inverse Z satisfies
    ``LᵀZ = D⁻¹L⁻¹`` (lower triangular), so column by column from the last,
    ``Z[S, j] = −Z[S, S]·L[S, j]`` and ``Z[j, j] = 1/D_j − L[S, j]ᵀZ[S, j]`` with S the
    below-diagonal structure of column j.  Only entries on the factor's pattern are needed
    (S ∪ {j} is a clique of the filled graph), so the work is Σ_j |S_j|² — for a pose graph of
    10⁴ vertices about a second, against minutes for the dense inverse.
    """
    G, p = explicit_factor(A)
    n = G.shape[0]
    colptr, rows = G.indptr, G.indices.astype(np.int64)
    cols = np.repeat(np.arange(n), np.diff(colptr))
    pivot = G.data[colptr[:-1]]
    unit = G.data / pivot[cols]
    keys = cols * n + rows  # sorted: CSC with sorted rows
    Z = np.zeros_like(G.data)
    for j in range(n - 1, -1, -1):
        first, stop = colptr[j] + 1, colptr[j + 1]
        S, column = rows[first:stop], unit[first:stop]
        lower, upper = np.tril_indices(S.size)
        values = Z[np.searchsorted(keys, S[upper] * n + S[lower])]
        block = np.empty((S.size, S.size))
        block[lower, upper] = values
        block[upper, lower] = values
        z = -block @ column
        Z[first:stop] = z
        Z[colptr[j]] = 1.0 / pivot[j] ** 2 - column @ z
    diagonal = np.empty(n)
    diagonal[p] = Z[colptr[:-1]]
    return diagonal
