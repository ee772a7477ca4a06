"""The PS normal equations of f in closed form, with what does not change between iterations set once.

For the isotropic objective f the linearisation of :mod:`swarmpose.pgo.linearise` ((52)/(53), lever
arm a_k) has ``J_k = [[−I, M, I, 0], [0, −I, 0, I]]`` with ``M = [a_k]×``, ``W_k = diag(τ_kI_d,
2κ_kI_r)`` and ``r_k = [r_t; r_r] = [t_j − t_i − R_it̃_k; −s(Q_k)]``, so on ``[Δp_i, δ_i, Δp_j, δ_j]``::

    J_kᵀW_kJ_k = [[ τI,   −τM,          −τI,   0   ],
                  [−τMᵀ,   τMᵀM + 2κI,   τMᵀ, −2κI ],
                  [−τI,    τM,           τI,   0   ],
                  [ 0,    −2κI,          0,    2κI ]],
    J_kᵀW_kr_k = [−τr_t; τMᵀr_t − 2κr_r; τr_t; 2κr_r].

The τ and κ entries are the same at every estimate, so they are written once; an iteration writes
only the lever-arm blocks, and takes the residuals from the evaluation of f that accepted its step
(:meth:`IsotropicSystem.evaluate`).  Neither J nor W is formed and no residual is computed twice,
which is what the time of a PS iteration on a graph of a few hundred poses consists of
(``docs/solvers.md``, "Small graphs").  :func:`~swarmpose.pgo.linearise.linearise` stays the general
form (the full-information objective, the distributed solvers); the tests check that both agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmpose.geometry.rotation import cross, rotation_dim, s_vector
from swarmpose.pgo.cost import sesync_parts
from swarmpose.pgo.linearise import LEVER_ESTIMATE, BlockSystem
from swarmpose.problem.graph import PoseGraph


@dataclass(frozen=True)
class Evaluation:
    """An estimate, its objective value, and the pieces of that evaluation its normal equations reuse."""

    t: np.ndarray
    R: np.ndarray
    cost: float
    reuse: tuple[np.ndarray, ...] = ()


class IsotropicSystem:
    """f and its Gauss–Newton normal equations on ``system`` (a :class:`BlockSystem` with b = d + r)."""

    def __init__(self, graph: PoseGraph, system: BlockSystem, lever: str = LEVER_ESTIMATE) -> None:
        d = graph.dimension
        b = d + rotation_dim(d)
        self._graph, self._system, self._lever, self._d, self._b = graph, system, lever, d, b
        self._tau = graph.tau
        self._kappa2 = 2.0 * graph.kappa
        w = np.concatenate([np.repeat(self._tau[:, None], d, 1), np.repeat(self._kappa2[:, None], b - d, 1)], 1)
        sign = np.array([[1.0, -1.0], [-1.0, 1.0]])
        constant = sign[None, :, None, :, None] * (w[:, None, :, None, None] * np.eye(b)[None, None, :, None, :])
        self._constant = constant.reshape(graph.m, 2 * b, 2 * b)

    def evaluate(self, t: np.ndarray, R: np.ndarray) -> Evaluation:
        """f at ``(t, R)``, keeping ``C_k = R_iR̃_k``, ``R_j``, the lever arm and ``r_t``."""
        g = self._graph
        R_i, R_j = R[g.i], R[g.j]
        frames = R_i @ g.R
        rotated = np.einsum("kab,kb->ka", R_i, g.t)
        difference = t[g.j] - t[g.i]
        r_t = difference - rotated
        cost = sesync_parts(g, R_j - frames, r_t).total
        return Evaluation(t, R, cost, (frames, R_j, difference if self._lever == LEVER_ESTIMATE else rotated, r_t))

    def normal_equations(self, at: Evaluation) -> tuple[np.ndarray, np.ndarray]:
        """``(H, g)`` of the module docstring at an evaluated estimate, H as its block values
        (:meth:`BlockSystem.sum_blocks`); the step is ``−H⁻¹g``."""
        frames, R_j, arm, r_t = at.reuse
        d, b = self._d, self._b
        r_r = -s_vector(frames @ np.swapaxes(R_j, 1, 2))
        M = cross(arm)
        tM = self._tau[:, None, None] * M
        tMt = np.swapaxes(tM, 1, 2)
        Hk = self._constant.copy()
        Hk[:, :d, d:b] = -tM
        Hk[:, d:b, :d] = -tMt
        Hk[:, d:b, d:b] += tMt @ M
        Hk[:, d:b, b : b + d] = tMt
        Hk[:, b : b + d, d:b] = tM
        t_rt = self._tau[:, None] * r_t
        k_rr = self._kappa2[:, None] * r_r
        gk = np.empty((r_t.shape[0], 2 * b))
        gk[:, :d] = -t_rt
        gk[:, d:b] = (tMt @ r_t[:, :, None])[:, :, 0] - k_rr
        gk[:, b : b + d] = t_rt
        gk[:, b + d :] = k_rr
        return self._system.sum_blocks(Hk), self._system.sum_gradient(gk)
