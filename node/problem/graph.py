"""Measurement graphs: poses, directed relative measurements, and their sparse matrices.

A :class:`PoseGraph` holds ``n`` poses and ``m`` *directed* measurements ``k = (i_k → j_k)``,
each a relative pose ``(t̃_k, R̃_k)`` of pose ``j_k`` seen from pose ``i_k`` plus optional
information.  Several measurements of the same pair are separate measurements: every
sparse matrix here (Laplacian, incidence) counts each one, as the cost functions do.

scipy is imported by the functions that build sparse matrices, when first called: loading a
scenario (and checking that it is connected, :func:`components`) needs none, so an agent
process never loads scipy (docs/consensus.md, "Start-up").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from swarmpose.errors import DisconnectedGraphError

if TYPE_CHECKING:
    import scipy.sparse as sp

# Above this many vertices spectra come from a sparse eigensolver, not a dense one.
DENSE_SPECTRUM_MAX = 400


@dataclass(frozen=True)
class PoseGraph:
    """Poses ``0..n-1`` in ``dimension`` 2 or 3 and ``m`` directed relative measurements.

    ``information`` is the per-measurement information matrix in g2o's order
    (3-D: ``[x y z qx qy qz]``, 6×6; 2-D: ``[x y θ]``, 3×3) or ``None``.
    ``kappa``/``tau`` are the scalar rotation/translation weights of the SE-Sync cost
    (see :mod:`swarmpose.tools.formats.g2o` for how they follow from the information).
    ``initial_t``/``initial_R`` are a vertex guess (g2o VERTEX lines), when known.
    ``ids`` are the file's own vertex ids of poses ``0..n-1`` (``None``: the identity).
    ``rotation_source``/``initial_rotation_source`` are the rotations as a g2o file wrote
    them (3-D: quaternions ``(qx, qy, qz, qw)``, unnormalised; 2-D: yaw angles), kept so
    that :func:`swarmpose.tools.formats.g2o.write_g2o` reproduces the file's values bit for bit; the writer
    uses a row only while it still gives exactly the matching row of ``R``/``initial_R``.
    ``lines`` are the file lines of the measurements (``None``: not read from a file), so that a
    check that needs more than the reader checks (the full-information objective's positive-definite
    matrices) names the line; they are where the measurements came from, not part of the graph.
    """

    dimension: int
    n: int
    i: np.ndarray
    j: np.ndarray
    t: np.ndarray
    R: np.ndarray
    kappa: np.ndarray
    tau: np.ndarray
    information: np.ndarray | None = None
    initial_t: np.ndarray | None = None
    initial_R: np.ndarray | None = None
    fixed: tuple[int, ...] = field(default=())
    ids: np.ndarray | None = None
    rotation_source: np.ndarray | None = None
    initial_rotation_source: np.ndarray | None = None
    lines: np.ndarray | None = None

    @property
    def m(self) -> int:
        """Number of directed measurements."""
        return int(self.i.shape[0])

    def laplacian(self, weights: np.ndarray | None = None) -> sp.csr_matrix:
        """Weighted graph Laplacian ``L = Āᵀ·W·Ā`` (n×n), every measurement counted."""
        return laplacian(self.n, self.i, self.j, weights)

    def incidence(self, anchor: int | None = 0) -> sp.csr_matrix:
        """Incidence matrix (m×n, row k: −1 at i_k, +1 at j_k); with ``anchor`` its column removed."""
        return incidence(self.n, self.i, self.j, anchor)

    def neighbours(self) -> list[np.ndarray]:
        """Sorted distinct undirected neighbours of every vertex."""
        return neighbours(self.n, self.i, self.j)

    def components(self) -> list[list[int]]:
        """Connected components (undirected), largest first."""
        return components(self.n, self.i, self.j)

    def check_connected(self, source: str | None = None) -> None:
        """Raise :class:`DisconnectedGraphError` naming the components unless connected."""
        check_connected(self.n, self.i, self.j, source)


def isotropic_information(dimension: int, kappa: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Diagonal information matrices, in g2o's order, whose SE-Sync weights are ``kappa``, ``tau``.

    The g2o reader (:mod:`swarmpose.tools.formats.g2o`) maps information to weights by
    ``τ = d / tr(I_tt⁻¹)`` and, in 3-D, ``κ = 3 / (2·tr(I_RR⁻¹))`` (2-D: ``κ = I_θθ``), so this is
    ``diag(τ·I₃, 2κ·I₃)`` in 3-D and ``diag(τ·I₂, κ)`` in 2-D: ``(m, 6, 6)`` or ``(m, 3, 3)``.
    """
    tau, kappa = np.asarray(tau, dtype=np.float64), np.asarray(kappa, dtype=np.float64)
    rotation_info = 2.0 * kappa if dimension == 3 else kappa
    r = dimension * (dimension - 1) // 2
    diagonal = np.concatenate([np.repeat(tau[:, None], dimension, 1), np.repeat(rotation_info[:, None], r, 1)], 1)
    return diagonal[:, :, None] * np.eye(dimension + r)


def adjacency(n: int, i: np.ndarray, j: np.ndarray, weights: np.ndarray | None = None) -> sp.csr_matrix:
    """Symmetric weighted adjacency (n×n); repeated measurements add their weights."""
    import scipy.sparse as sp

    w = np.ones(len(i)) if weights is None else np.asarray(weights, dtype=np.float64)
    rows = np.concatenate([i, j])
    cols = np.concatenate([j, i])
    A = sp.coo_matrix((np.concatenate([w, w]), (rows, cols)), shape=(n, n)).tocsr()
    A.sum_duplicates()
    return A


def laplacian(n: int, i: np.ndarray, j: np.ndarray, weights: np.ndarray | None = None) -> sp.csr_matrix:
    """Weighted Laplacian ``D − W`` with every measurement counted (self-loops excluded)."""
    import scipy.sparse as sp

    W = adjacency(n, i, j, weights)
    deg = np.asarray(W.sum(axis=1)).ravel()
    return (sp.diags(deg) - W).tocsr()


def incidence(n: int, i: np.ndarray, j: np.ndarray, anchor: int | None = 0) -> sp.csr_matrix:
    """Directed incidence matrix Ā (m×n), or the reduced A without column ``anchor``."""
    import scipy.sparse as sp

    m = len(i)
    rows = np.concatenate([np.arange(m), np.arange(m)])
    cols = np.concatenate([i, j])
    vals = np.concatenate([-np.ones(m), np.ones(m)])
    A = sp.csr_matrix((vals, (rows, cols)), shape=(m, n))
    if anchor is None:
        return A
    keep = np.delete(np.arange(n), anchor)
    return A[:, keep].tocsr()


def neighbours(n: int, i: np.ndarray, j: np.ndarray) -> list[np.ndarray]:
    """Distinct undirected neighbours of each vertex, sorted."""
    A = adjacency(n, i, j)
    return [np.sort(A.indices[A.indptr[v] : A.indptr[v + 1]]) for v in range(n)]


def components(n: int, i: np.ndarray, j: np.ndarray) -> list[list[int]]:
    """Connected components of the undirected graph, largest first (each sorted, ties by first vertex).

    Union–find with path halving over the edge list, in plain Python: linear in the edges and
    without scipy (every agent process checks its scenario's connectivity at start-up).
    """
    parent = list(range(n))

    def root(v: int) -> int:
        while parent[v] != v:
            parent[v] = parent[parent[v]]
            v = parent[v]
        return v

    for a, b in zip(np.asarray(i).tolist(), np.asarray(j).tolist(), strict=True):
        ra, rb = root(a), root(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    groups: dict[int, list[int]] = {}
    for v in range(n):
        groups.setdefault(root(v), []).append(v)
    return sorted(groups.values(), key=lambda g: (-len(g), g[0]))


def check_connected(n: int, i: np.ndarray, j: np.ndarray, source: str | None = None) -> None:
    """Raise :class:`DisconnectedGraphError` unless the graph on ``n`` vertices is connected."""
    if n <= 1:
        return
    comps = components(n, i, j)
    if len(comps) > 1:
        raise DisconnectedGraphError(comps, source)


def degree_stats(L: sp.spmatrix) -> dict[str, float]:
    """min/median/max of the (weighted) degrees on the Laplacian's diagonal."""
    deg = L.diagonal()
    return {"min": float(deg.min()), "median": float(np.median(deg)), "max": float(deg.max())}


def laplacian_extremes(L: sp.spmatrix) -> tuple[float, float]:
    """λ₂ (algebraic connectivity) and λmax of a symmetric Laplacian.

    Dense ``eigvalsh`` for small graphs; otherwise ARPACK: λmax directly, λ₂ by
    shift-invert just below 0 (``L − σI`` is positive definite for σ < 0, so the
    factorisation exists although L itself is singular).
    """
    n = L.shape[0]
    if n == 1:
        return 0.0, 0.0
    if n <= DENSE_SPECTRUM_MAX:
        ev = np.linalg.eigvalsh(L.toarray())
        return float(ev[1]), float(ev[-1])
    import scipy.sparse as sp
    from scipy.sparse.linalg import eigsh

    L = sp.csc_matrix(L, dtype=np.float64)
    lam_max = float(eigsh(L, k=1, which="LA", return_eigenvectors=False, tol=1e-8)[0])
    sigma = -1e-3 * max(lam_max, 1.0) / n
    low = eigsh(L, k=2, sigma=sigma, which="LM", return_eigenvectors=False, tol=1e-10)
    return float(np.sort(low)[1]), lam_max
