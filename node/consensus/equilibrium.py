"""Theorem 3: the equilibrium set of ``ż = −(L⊗I)z − δ`` (systems (8), (12), (17)), and the drift.

For a connected graph and minimally consistent offsets (``Σ_i δ_i = 0``, Definition 2 on
the offsets actually used) the equilibria are the set (9)/(11)::

    E = { −(L⊗I)⁺δ + 1⊗c : c ∈ ℝ^d }.

The paper writes it through an SVD of ``L⊗I``.  Here, up to :data:`DENSE_MAX_VERTICES`
vertices, ``L⁺`` is formed once as ``(L + J)⁻¹ − J`` with ``J = 11ᵀ/n`` (``L + J`` has L's
eigenvalues on ``1⊥`` and 1 on ``1``), and ``−L⁺δ`` is one matrix product; SciPy's sparse LU
(``scipy.sparse.linalg``) is not imported, a large part of an observer's start-up CPU for a
small team.  Larger graphs use the
*grounded* Laplacian (vertex 0's row and column removed, which is positive definite for a
connected graph) with one sparse LU factorisation, so it scales to n ≥ 1000:
``L_g y_g = −δ_g``, ``y_0 = 0``, then the mean is removed (``L⁺δ ⊥ 1``).  The dropped equation
is implied because ``Σ_i δ_i = 0``.

The mean is invariant under minimal consistency (why the translation-only system has an
equilibrium *point*).  Proof: for the stacked dynamics ``ż = −(L⊗I)z − δ``,
``d/dt Σ_i z_i = (1ᵀ⊗I)ż = −((1ᵀL)⊗I)z − Σ_i δ_i = −Σ_i δ_i``, because L is symmetric with
``L1 = 0`` so ``1ᵀL = 0``.  The same holds exactly for every synchronous Euler step,
``Σ z(k+1) = Σ z(k) − εΣ δ``.  So ``Σ δ = 0`` ⇔ the mean of the estimates never moves, and
the trajectory converges (Corollary 2) to the one point of E with that mean:
``c = mean(z(0))``.  Under law (21) the translation offsets cancel pair by pair for any
rotation estimates, so the mean of t̂ is invariant in pose mode too and the translations
converge to ``−L⁺δ_t(x̂_∞) + 1⊗mean(t̂(0))``.  The rotation system (12) has ``Γ`` in front
(``Σ_i Γ_i(·)`` need not vanish), so for rotations only the set is determined.

If ``Σ δ ≠ 0`` there is no equilibrium: the component of δ along 1 cannot be cancelled
by ``(L⊗I)z`` and the mean moves by ``−(ε/n)·Σ δ`` per synchronous step (:func:`drift`)
while the shape converges to ``−L⁺δ``: a rigidly drifting formation.

The observer calls this with the graph it gathers from the network, so everything here
takes plain arrays.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from swarmpose.errors import SwarmposeError
from swarmpose.problem.graph import check_connected, laplacian

# ‖Σδ‖ below this fraction of Σ‖δ_i‖ counts as minimally consistent (rounding of the sums).
CONSISTENCY_RTOL = 1e-9
# Graphs up to this many vertices get a dense L⁺ (n² floats; a product per evaluation), larger
# ones a sparse LU of the grounded Laplacian.
DENSE_MAX_VERTICES = 500



class Equilibrium:
    """Theorem 3 for one graph: the grounded Laplacian is factorised once, reused for every δ.

    ``edges`` are the undirected edges of the consensus graph, each once (the paper's L
    is the unweighted Laplacian of the neighbour structure).
    """

    def __init__(self, n: int, edges: np.ndarray) -> None:
        edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        check_connected(n, edges[:, 0], edges[:, 1])
        self.n = n
        self.laplacian = L = laplacian(n, edges[:, 0], edges[:, 1])
        self._pinv: np.ndarray | None = None
        self._lu: Any = None
        if n <= DENSE_MAX_VERTICES:
            J = np.full((n, n), 1.0 / n)
            self._pinv = np.linalg.inv(L.toarray() + J) - J
        else:
            from scipy.sparse.linalg import splu

            self._lu = splu(L[1:, 1:].tocsc())

    def formation(self, delta: np.ndarray) -> np.ndarray:
        """``−(L⊗I)⁺δ`` as an (n, d) array: the zero-mean point of the set (9)/(11).

        For inconsistent δ, the component along 1 is dropped first: this is then the shape
        of the drifting formation (least-squares solution of ``(L⊗I)z = −δ``).
        """
        delta = np.asarray(delta, dtype=np.float64).reshape(self.n, -1)
        b = -(delta - delta.mean(axis=0))
        if self._pinv is not None:
            y = self._pinv @ b
        else:
            y = np.zeros_like(b)
            y[1:] = self._lu.solve(np.ascontiguousarray(b[1:]))
        return y - y.mean(axis=0)

    def point(self, delta: np.ndarray, mean: npt.ArrayLike) -> np.ndarray:
        """The point of the set with the given mean (Theorem 3 with ``c = mean``)."""
        return self.formation(delta) + np.asarray(mean, dtype=np.float64)

    def nearest(self, state: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """The point of the set nearest to ``state``: ``argmin_c ‖state − f − 1⊗c‖`` is ``c = mean(state)``."""
        state = np.asarray(state, dtype=np.float64)
        return self.formation(delta) + state.mean(axis=0)

    def distance_to_set(self, state: np.ndarray, delta: np.ndarray) -> float:
        """Relative distance of ``state`` (n, d) to the set (9)/(11) (:func:`relative_distance`)."""
        return relative_distance(state, self.nearest(state, delta))

    def distance_to_point(self, state: np.ndarray, delta: np.ndarray, mean: npt.ArrayLike) -> float:
        """Relative distance of ``state`` to the point with the given mean — for translations under
        a mean-preserving law (translation-only, or (21)), ``mean`` is that of the initial estimates."""
        return relative_distance(state, self.point(delta, mean))


def minimal_violation(delta: np.ndarray) -> float:
    """``‖Σ_i δ_i‖`` (Definition 2 on the offsets of (8)/(12)/(17), global frame)."""
    return float(np.linalg.norm(np.asarray(delta, dtype=np.float64).sum(axis=0)))


def is_minimally_consistent(delta: np.ndarray) -> bool:
    """``‖Σδ_i‖ ≤ CONSISTENCY_RTOL·Σ‖δ_i‖``: zero up to the rounding of the sum."""
    delta = np.asarray(delta, dtype=np.float64)
    return minimal_violation(delta) <= CONSISTENCY_RTOL * float(np.linalg.norm(delta, axis=1).sum())


def drift(delta: np.ndarray, eps: float) -> np.ndarray:
    """Displacement of the mean estimate per synchronous Euler step: ``−(ε/n)·Σ_i δ_i``.

    Exact for translations (any law: ``Σ_i (L t)_i = 0``).  For 3-D rotations it is the
    body-frame rate ``ω`` every agent turns at once the formation drifts rigidly (Γ only
    maps it into axis-angle coordinates); exact in 2-D, where Γ = 1.
    """
    delta = np.asarray(delta, dtype=np.float64)
    return -(eps / delta.shape[0]) * delta.sum(axis=0)


def relative_distance(state: np.ndarray, target: np.ndarray) -> float:
    """``‖state − target‖ / ‖target‖`` (absolute when the target is exactly 0)."""
    state = np.asarray(state, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if state.shape != target.shape:
        raise SwarmposeError(f"state has shape {state.shape}, equilibrium {target.shape}")
    scale = float(np.linalg.norm(target))
    dist = float(np.linalg.norm(state - target))
    return dist / scale if scale > 0.0 else dist
