"""One agent's block Gauss–Newton step: PS (Algorithm 2) restricted to its own poses.

The team minimises the SE-Sync cost ``f = Σ_k κ_k‖R_j − R_iR̃_k‖²_F + τ_k‖t_j − t_i − R_it̃_k‖²``
(eq. (10) with λ = τ, ω = κ).  Split f by agent A: ``f = f_A(x_A, x_∂A) + f_rest(x_{−A})`` where
``f_A`` sums the measurements incident to A's poses (:class:`swarmpose.problem.local_graph.LocalGraph`) and
``f_rest`` does not contain A's poses at all.  Hence, moving only A's poses,

    f(x_A', x_{−A}) − f(x_A, x_{−A}) = f_A(x_A', x_∂A) − f_A(x_A, x_∂A):

the change of the global cost is exactly the change of the local one (block coordinate descent).

The step.  With the neighbours' separator poses x_∂A held at the values the agent holds, it
linearises f_A in the paper's parameterisation — left updates ``R_v ← Ψ(δ_v)R_v`` with
δ = a·sinθ (eqs. (6), (14), (15)), ``t_v ← t_v + Δp_v`` — exactly as PS does on the whole graph
(:func:`swarmpose.pgo.linearise.linearise`, eqs. (52)/(53), estimate lever arm), and solves the
normal equations of its own poses only (:class:`swarmpose.pgo.linearise.BlockSystem` with the
foreign poses held: a 6×6 system for one pose in 3-D; the gauge stays free,
:mod:`swarmpose.problem.local_graph`).  The step is applied with the retraction (23) (δ projected onto the
unit ball, :func:`swarmpose.geometry.rotation.retract`).

Acceptance.  The Gauss–Newton direction is a descent direction of f_A (H positive definite), so
some step length decreases f_A; starting from ``scale`` ∈ (0, 2) (1: the full step; above 1,
over-relaxation, which the quadratic model accepts at once: f_A drops by (s − s²/2)·dᵀH_AA d) the
length is halved until the *exact* ``f_A`` at the candidate, with the same foreign values, is ≤
its value before (as :mod:`swarmpose.pgo.ps` does).  If no length down to ``scale·2⁻³⁰`` decreases it, the step is
rejected and the poses stay.  So **a block update never increases the local objective at the
values it was computed with** — whatever those values are, stale or not — and, by the identity
above, never increases f when those values are the neighbours' current ones (any serial order:
Gauss–Seidel, asynchronous single-agent updates with delivered messages).  When they are stale
the global change differs from the local one only through the separator measurements to the
neighbours that moved meanwhile (``docs/distributed.md``: why that makes concurrent updates a
Jacobi step, and the damping ``scale`` = ½ that keeps that monotone in the quadratic regime).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from swarmpose.geometry.rotation import retract, rotation_dim
from swarmpose.pgo.cost import ISOTROPIC, sesync_cost
from swarmpose.pgo.linalg import NotPositiveDefiniteError, SparseCholesky
from swarmpose.pgo.linearise import BlockSystem, linearise
from swarmpose.pgo.ps import MAX_HALVINGS
from swarmpose.problem.local_graph import LocalGraph

# A block is settled when its accepted step lowered f_A by at most this fraction of f_A.
SETTLED_DECREASE = 1e-10
# Levenberg–Marquardt damping tried, in turn, when the block normal matrix is numerically singular.
FALLBACK_DAMPING = tuple(10.0**e for e in range(-12, 3, 2))


@dataclass(frozen=True)
class StepReport:
    """One block update: local cost before/after (at the same foreign values), the step length
    taken (0: rejected), the largest ‖δ_v‖ and ‖Δp_v‖ applied, the gradient norm ‖Jᵀ W r‖ of f_A
    over the agent's poses before the step, and whether the block is settled (its decrease is at
    most :data:`SETTLED_DECREASE`·f_A, or no length decreased f_A)."""

    cost_before: float
    cost_after: float
    length: float
    max_rotation_step: float
    max_translation_step: float
    gradient_norm: float
    settled: bool


class BlockGaussNewton:
    """Agent A's estimates of its poses, ``t (k, d)`` and ``R (k, d, d)``, and its Gauss–Newton step.

    Foreign values are passed to every call as arrays aligned with ``local.foreign``:
    ``foreign_t (q, d)``, ``foreign_R (q, d, d)``.  The sparsity pattern of the block system is
    built once, and so is the symbolic Cholesky analysis; each step refactorises numerically.
    """

    def __init__(self, local: LocalGraph, t: np.ndarray, R: np.ndarray,
                 settled_decrease: float = SETTLED_DECREASE) -> None:
        self.local = local
        self.t = np.array(t, dtype=np.float64, copy=True).reshape(local.k, local.dimension)
        self.R = np.array(R, dtype=np.float64, copy=True).reshape(local.k, local.dimension, local.dimension)
        self.settled_decrease = settled_decrease
        d = local.dimension
        self._block = d + rotation_dim(d)
        free = local.free(anchor=False)
        self._moving = free[: local.k]
        g = local.graph
        self._system = BlockSystem(g.n, g.i, g.j, free, self._block)
        self._factor: SparseCholesky | None = None

    def _stack(self, t: np.ndarray, R: np.ndarray, foreign_t: np.ndarray,
               foreign_R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = self.local.dimension
        return (np.concatenate([t, np.asarray(foreign_t, dtype=np.float64).reshape(-1, d)]),
                np.concatenate([R, np.asarray(foreign_R, dtype=np.float64).reshape(-1, d, d)]))

    def local_cost(self, foreign_t: np.ndarray, foreign_R: np.ndarray) -> float:
        """f_A: the SE-Sync cost of the measurements incident to the agent's poses."""
        return self._cost(self.t, self.R, foreign_t, foreign_R)

    def _cost(self, t: np.ndarray, R: np.ndarray, foreign_t: np.ndarray, foreign_R: np.ndarray) -> float:
        return sesync_cost(self.local.graph, *self._stack(t, R, foreign_t, foreign_R)).total

    def step(self, foreign_t: np.ndarray, foreign_R: np.ndarray, scale: float = 1.0) -> StepReport:
        """One block Gauss–Newton update (module docstring), first trying length ``scale`` ∈ (0, 2)."""
        if not 0.0 < scale < 2.0:
            raise ValueError(f"step scale must be in (0, 2), got {scale}")
        d, b = self.local.dimension, self._block
        t_all, R_all = self._stack(self.t, self.R, foreign_t, foreign_R)
        before = sesync_cost(self.local.graph, t_all, R_all).total
        if not self._moving.any() or not np.isfinite(before):
            # a one-pose team (its only pose is the anchor), or foreign values so far out (finite,
            # so the wire admits them) that f_A overflows: no length can be shown to lower it
            return StepReport(before, before, 0.0, 0.0, 0.0, 0.0, True)
        H, g = self._system.assemble(linearise(self.local.graph, t_all, R_all, ISOTROPIC))
        solution = self._solve(H, g)
        if solution is None:  # not even the most damped system factorised (non-finite values)
            return StepReport(before, before, 0.0, 0.0, 0.0, float(np.linalg.norm(g)), True)
        direction = np.zeros((self.local.k, b))
        direction[self._moving] = -solution.reshape(-1, b)
        length = scale
        for _ in range(MAX_HALVINGS + 1):
            step = length * direction
            t_new, R_new = self.t + step[:, :d], retract(self.R, step[:, d:])
            after = self._cost(t_new, R_new, foreign_t, foreign_R)
            if after <= before:
                break
            length *= 0.5
        else:
            return StepReport(before, before, 0.0, 0.0, 0.0, float(np.linalg.norm(g)), True)
        self.t, self.R = t_new, R_new
        return StepReport(
            cost_before=before,
            cost_after=after,
            length=length,
            max_rotation_step=float(np.max(np.linalg.norm(step[:, d:], axis=1))),
            max_translation_step=float(np.max(np.linalg.norm(step[:, :d], axis=1))),
            gradient_norm=float(np.linalg.norm(g)),
            settled=before - after <= self.settled_decrease * before,
        )

    def _solve(self, H: sp.csr_matrix, g: np.ndarray) -> np.ndarray | None:
        """``H⁻¹g``, or ``(H + μ·diag(H))⁻¹g`` for the first μ of :data:`FALLBACK_DAMPING` that
        factorises when H itself does not (CHOLMOD meets a non-positive pivot: a block constrained
        only through measurements whose information spans many orders of magnitude, or foreign
        values far outside the basin).  Any such μ keeps a descent direction (the matrix stays
        positive definite), so the acceptance rule still applies; None if none factorises."""
        for mu in (0.0, *FALLBACK_DAMPING):
            damped = H
            if mu:
                damped = H.copy()
                damped.setdiag(H.diagonal() * (1.0 + mu) + mu * float(np.mean(np.abs(H.diagonal()))))
            try:
                self._factor = SparseCholesky(damped) if self._factor is None else self._factor.refactor(damped)
            except NotPositiveDefiniteError:
                continue
            solution = self._factor.solve(g)
            if np.all(np.isfinite(solution)):
                return solution
        return None

    def separator(self, for_agent: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(ids, t, R)`` of the own poses neighbour ``for_agent`` needs (its foreign poses here)."""
        ids = self.local.sends[for_agent]
        slots = self.local.own_slots(ids)
        return ids, self.t[slots].copy(), self.R[slots].copy()
