"""The structural parameter ā of §VI: how the graph's shape scales RS's convergence bound.

(46): ``ā = √max diag(A‡A‡ᵀ)`` with ``A‡ = (AᵀΩA)⁻¹AᵀΩ`` (22), A the reduced incidence matrix;
(47): with equal weights ``A‡A‡ᵀ = (AᵀA)⁻¹ = 𝓛⁻¹``, the inverse reduced Laplacian, whose largest
diagonal entry is its max norm (Proposition 2) — the effective resistance from the anchor to the
farthest pose.  (50): a complete graph on n + 1 vertices has ``ā = √(2/(n + 1))``.

Exact methods, never the dense n×n inverse: for (47), selected inversion of the sparse Cholesky
factor of 𝓛 (:func:`swarmpose.pgo.linalg.inverse_diagonal`; its cost is measured in
``docs/solvers.md``); for (46), whose matrix is not an inverse, one factorisation of AᵀΩA and
solves for the identity in column blocks, keeping ``diag(X_bᵀ·AᵀΩ²A·X_b)`` of each block
(O(n·nnz) work, O(n·block) memory).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from swarmpose.pgo.laplacian import LaplacianSystem
from swarmpose.pgo.linalg import inverse_diagonal
from swarmpose.problem.graph import PoseGraph, laplacian

# Right-hand sides per block solve: 10⁴ × 512 doubles ≈ 40 MB of workspace.
BLOCK = 512


@dataclass(frozen=True)
class Structure:
    """ā, the pose where diag(A‡A‡ᵀ) peaks, and the weights used (``equal``: (47); ``weighted``: (46))."""

    abar: float
    vertex: int
    weights: str


def _sandwich_diagonal(system: LaplacianSystem, S: sp.spmatrix) -> np.ndarray:
    """diag(𝓛_Ω⁻¹·S·𝓛_Ω⁻¹) over the free poses, in column blocks."""
    size = system.matrix.shape[0]
    out = np.empty(size)
    for start in range(0, size, BLOCK):
        stop = min(start + BLOCK, size)
        rhs = np.zeros((size, stop - start))
        rhs[np.arange(start, stop), np.arange(stop - start)] = 1.0
        X = system.factor.solve(rhs)
        out[start:stop] = np.einsum("ab,ab->b", X, S @ X)
    return out


def structural_parameter(graph: PoseGraph, weights: np.ndarray | None = None, anchor: int = 0) -> Structure:
    """ā of (47) (``weights=None``) or of (46) with ``Ω = diag(weights)``, anchored at ``anchor``.

    Raises :class:`~swarmpose.errors.DisconnectedGraphError` for a disconnected graph (𝓛 singular).
    """
    graph.check_connected()
    free = np.ones(graph.n, dtype=bool)
    free[anchor] = False
    if weights is None:
        reduced = laplacian(graph.n, graph.i, graph.j)[free][:, free]
        diagonal = inverse_diagonal(reduced)
    else:
        w = np.asarray(weights, dtype=np.float64)
        system = LaplacianSystem(graph.n, graph.i, graph.j, w, free)
        diagonal = _sandwich_diagonal(system, system.gram(w * w))
    k = int(np.argmax(diagonal))
    return Structure(
        float(np.sqrt(diagonal[k])), int(np.flatnonzero(free)[k]), "equal" if weights is None else "weighted"
    )


def complete_graph_abar(vertices: int) -> float:
    """(50): ā of the complete graph on ``vertices`` = n + 1 vertices, √(2/(n + 1))."""
    return float(np.sqrt(2.0 / vertices))
