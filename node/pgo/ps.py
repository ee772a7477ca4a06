"""PS, Algorithm 2: Gauss–Newton pose synchronisation on δ and the positions jointly.

Each iteration linearises the objective at the current poses (:mod:`swarmpose.pgo.linearise`: the
system G of (53) for f, or the Appendix A form (62) with the information matrices), solves the
sparse normal equations ``GᵀG·x = −Gᵀr`` (56) with a sparse Cholesky factorisation whose
symbolic analysis is done once, and applies ``t ← t + Δp``, ``R ← Ψ(δ)R`` (lines 15–20, δ
projected onto the unit ball).  It stops on the paper's rules (§VIII): ``max_i‖δ_i‖ ≤ δ_th``,
a relative cost change ``|Δf|/f ≤ cost_th``, or ``itr_max`` iterations.  For f, the positions are
finally recomputed from (13) (line 24) — the exact minimiser for the final rotations.

One safeguard the paper does not have: a step that increases the objective is halved until it
does not (backtracking along the Gauss–Newton direction, which is a descent direction).  From
RS on the shared datasets the full step is always taken, so the iterates are Algorithm 2's; on
high-noise variants the bare iteration can overshoot by orders of magnitude and then wander
(garage with η = 40: f 2.3e3 → 1.3e5 on the first step, 100 iterations without converging),
while with halving it decreases monotonically and converges (73 iterations, f = 2019.63; the
paper's Table III has 2.020e3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmpose.geometry.rotation import retract, rotation_dim
from swarmpose.pgo.chordal import positions
from swarmpose.pgo.cost import FULL, ISOTROPIC, CostParts, objective
from swarmpose.pgo.isotropic import Evaluation, IsotropicSystem
from swarmpose.pgo.laplacian import LaplacianSystem
from swarmpose.pgo.linalg import SparseCholesky
from swarmpose.pgo.linearise import LEVER_ESTIMATE, BlockSystem, linearise
from swarmpose.pgo.pattern import PosePattern
from swarmpose.pgo.rs import DELTA_THRESHOLD, MAX_ITERATIONS
from swarmpose.problem.graph import PoseGraph

# §VIII: cost_th = 1e-7.
COST_THRESHOLD = 1e-7
# Halvings of a step that does not decrease the objective before giving up (2⁻³⁰ ≈ 1e-9).
MAX_HALVINGS = 30
# Floor of the denominator of the relative cost change (the smallest positive normal double).
TINY = float(np.finfo(float).tiny)


@dataclass(frozen=True)
class PSResult:
    """Poses after PS, the objective after each iteration (index 0: the start), why it stopped, and
    the objective's parts at the returned poses."""

    t: np.ndarray
    R: np.ndarray
    iterations: int
    converged: bool
    costs: tuple[float, ...]
    cost: CostParts


def pose_synchronisation(
    graph: PoseGraph,
    t0: np.ndarray,
    R0: np.ndarray,
    free: np.ndarray,
    information: str = ISOTROPIC,
    delta_threshold: float = DELTA_THRESHOLD,
    cost_threshold: float = COST_THRESHOLD,
    max_iterations: int = MAX_ITERATIONS,
    lever: str = LEVER_ESTIMATE,
    positions_system: LaplacianSystem | None = None,
    pattern: PosePattern | None = None,
) -> PSResult:
    """Algorithm 2 from ``(t0, R0)``; poses with ``free == False`` stay where they are.

    ``lever`` selects the linearisation of the translation term (:mod:`swarmpose.pgo.linearise`);
    ``positions_system`` is the factorised τ-Laplacian of (13) and ``pattern`` the graph's
    :class:`~swarmpose.pgo.pattern.PosePattern` for ``free``, when the caller has them.
    """
    free = np.asarray(free, dtype=bool)
    d = graph.dimension
    block = d + rotation_dim(d)
    system = BlockSystem(graph.n, graph.i, graph.j, free, block, pattern)
    model: IsotropicSystem | _Linearised = (
        IsotropicSystem(graph, system, lever)
        if information == ISOTROPIC
        else _Linearised(graph, system, information, lever)
    )
    at = model.evaluate(np.array(t0, dtype=np.float64, copy=True), np.array(R0, dtype=np.float64, copy=True))
    costs = [at.cost]
    step = np.zeros((graph.n, block))
    factor: SparseCholesky | None = None
    converged = False
    while len(costs) - 1 < max_iterations and not converged:
        H, g = model.normal_equations(at)
        if factor is None:
            factor = SparseCholesky.from_elements(*system.elements, system.size, H, auto=True)
        else:
            factor.refactor_data(H)
        step[free] = -factor.solve(g).reshape(-1, block)
        for _ in range(MAX_HALVINGS + 1):
            trial = model.evaluate(at.t + step[:, :d], retract(at.R, step[:, d:]))
            if trial.cost <= costs[-1]:
                break
            step *= 0.5
        else:  # no decrease along the direction at working precision: a stationary point
            converged = True
            break
        at = trial
        costs.append(trial.cost)
        max_delta = float(np.max(np.linalg.norm(step[:, d:], axis=1)))
        change = (costs[-2] - costs[-1]) / max(costs[-1], TINY)
        converged = max_delta <= delta_threshold or change <= cost_threshold
    t, R = at.t, at.R
    if information != FULL:
        t = positions(graph, R, t, free, positions_system)
    final = objective(graph, t, R, information)
    costs[-1] = final.total
    return PSResult(t, R, len(costs) - 1, converged, tuple(costs), final)


class _Linearised:
    """The normal equations of any objective through :func:`linearise` (the full-information F)."""

    def __init__(self, graph: PoseGraph, system: BlockSystem, information: str, lever: str) -> None:
        self._graph, self._system, self._information, self._lever = graph, system, information, lever

    def evaluate(self, t: np.ndarray, R: np.ndarray) -> Evaluation:
        """The objective at ``(t, R)``; nothing to reuse."""
        return Evaluation(t, R, objective(self._graph, t, R, self._information).total)

    def normal_equations(self, at: Evaluation) -> tuple[np.ndarray, np.ndarray]:
        """H's block values and g (:meth:`IsotropicSystem.normal_equations`' form)."""
        return self._system.assemble_blocks(linearise(self._graph, at.t, at.R, self._information, self._lever))
