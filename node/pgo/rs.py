"""RS, Algorithm 1: Gauss–Newton rotation synchronisation in the δ = a·sinθ parameterisation.

With ``Q_k = R_iR̃_kR_jᵀ`` (the paper's ``R̂_jZ_i^jR̂_iᵀ`` transposed, since ``Z_i^j = R̃_kᵀ``) the
linearised RS problem (18)–(19) is ``min Σ_k κ_k‖δ_j − δ_i − b_k‖²`` with ``b_k = s(Q_k) =
s(I − R̂_jZ_i^jR̂_iᵀ)`` (line 4): by Proposition 1 the Frobenius cost of the skew residual is
2‖·‖², a common factor that leaves the minimiser unchanged.  Its solution (21)
``Δ = (AᵀΩA)⁻¹AᵀΩB`` uses a matrix that never changes, so AᵀΩA is factorised once and each
iteration is one back-substitution with r right-hand sides (three in 3-D).  δ_i with ‖δ_i‖ > 1
are projected onto the unit sphere and applied by the retraction (23).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmpose.geometry.rotation import retract, s_vector
from swarmpose.pgo.cost import measurement_frames
from swarmpose.pgo.laplacian import LaplacianSystem
from swarmpose.pgo.pattern import PosePattern
from swarmpose.problem.graph import PoseGraph

# §VIII: δ_th = 1e-7 and itr_max = 100 for RS and PS.
DELTA_THRESHOLD = 1e-7
MAX_ITERATIONS = 100


@dataclass(frozen=True)
class RSResult:
    """Rotations after RS, the number of Gauss–Newton steps taken, and why it stopped."""

    R: np.ndarray
    iterations: int
    converged: bool
    max_delta: float


def rotation_synchronisation(
    graph: PoseGraph,
    R0: np.ndarray,
    free: np.ndarray,
    delta_threshold: float = DELTA_THRESHOLD,
    max_iterations: int = MAX_ITERATIONS,
    pattern: PosePattern | None = None,
    laplacian: LaplacianSystem | None = None,
) -> RSResult:
    """Algorithm 1 from ``R0``; poses with ``free == False`` (the anchor) do not move.

    Stops when ``max_i ‖δ_i‖ ≤ delta_threshold`` (converged) or after ``max_iterations`` steps.
    ``pattern`` is the graph's :class:`~swarmpose.pgo.pattern.PosePattern` for ``free``, when the caller has it;
    ``laplacian`` a :class:`LaplacianSystem` of the graph and ``free`` (other weights: the τ-Laplacian of
    (13)) whose symbolic analysis the κ-Laplacian then shares (:meth:`LaplacianSystem.reweighted`).
    """
    free = np.asarray(free, dtype=bool)
    if laplacian is None:
        system = LaplacianSystem(graph.n, graph.i, graph.j, graph.kappa, free, pattern)
    else:
        system = laplacian.reweighted(graph.kappa)
    R = np.array(R0, dtype=np.float64, copy=True)
    delta = np.zeros((graph.n, s_vector(R[:1]).shape[-1]))
    max_delta = np.inf
    iterations = 0
    while iterations < max_iterations and max_delta > delta_threshold:
        Q = measurement_frames(graph, R) @ np.swapaxes(R[graph.j], 1, 2)
        delta[free] = system.solve(s_vector(Q))
        R = retract(R, delta)
        max_delta = float(np.max(np.linalg.norm(delta, axis=1)))
        iterations += 1
    return RSResult(R, iterations, max_delta <= delta_threshold, max_delta)
