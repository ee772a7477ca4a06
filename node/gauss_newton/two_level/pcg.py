"""Two-level preconditioned conjugate gradients on the team's normal equations, one block per agent.

Block iterations (``swarmpose.gauss_newton.block.step``, ``swarmpose.gauss_newton.block.chordal``)
converge at a rate set by λ_min(D⁻¹H), D = blockdiag(H): 1e-7 on parking-garage, so they cannot
reach its optimum.  This module solves each linear system the team meets — the chordal
relaxation, the positions (13) and every Gauss–Newton step of PS — with conjugate gradients,
the block solve D⁻¹ as the one-level preconditioner and the coarse space Z of
:mod:`swarmpose.gauss_newton.two_level.coarse` (E = ZᵀHZ) as the second level, in one of two ways:

* ``deflated`` (default): deflated CG — DEF2 of Tang, Nabben, Vuik and Erlangga (2009), the
  deflated CG of Saad, Yeung, Erhel and Guyomarc'h (2000).  Start at ``x₀ = Z E⁻¹ Zᵀ b``, so that
  ``Zᵀr₀ = 0``, and precondition by ``Pᵀ D⁻¹``, ``Pᵀ = I − Z E⁻¹ Zᵀ H``: every search direction is
  H-orthogonal to Z, so the residuals stay orthogonal to it and CG runs on the deflated spectrum.
  The coarse space is built for every system, at its own linearisation point (P is a projection
  only for the E of the H being solved).  On garage's second Gauss–Newton step it needs a fifth
  to a seventh of the additive form's iterations (``docs/distributed.md``);
* ``additive``: ``M⁻¹ = D⁻¹ + Z E⁻¹ Zᵀ``, additive two-level Schwarz, its coarse space built at the
  first system of a family and kept — the method's first form, kept for comparison.

What each agent holds: its rows of H (:mod:`swarmpose.gauss_newton.two_level.system`), its
``Z_A``, its rows of HZ and E — a dense ``(Σ m_A)²`` matrix, the coarse problem, not the
measurements.  The iteration is a generator that yields its communication
(:mod:`swarmpose.gauss_newton.two_level.stages`): ``Exchange`` (separator rows of a vector to the
neighbours) and ``Gather`` (a few numbers from every agent, relayed neighbour to neighbour).
Every decision (stop) is taken from gathered numbers reduced with ``math.fsum`` — exactly
rounded, so every agent takes the same one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from swarmpose.gauss_newton.two_level.coarse import Coarse, coarse_space, single
from swarmpose.gauss_newton.two_level.stages import Exchange, Exchanged, Gather, Gathered, Program
from swarmpose.gauss_newton.two_level.system import Layout, LocalSystem, SystemBuilder
from swarmpose.pgo.linalg import NotPositiveDefiniteError, SparseCholesky

# A solve stops when its last CG_WINDOW iterations lowered the quadratic model by at most
# CG_RELATIVE of what the solve has lowered it so far (or an absolute amount the caller gives).
CG_RELATIVE = 1e-8
CG_WINDOW = 5
CG_MAX_ITERATIONS = 2000
PRECONDITIONERS = ("deflated", "additive")
PRECISIONS = ("single", "double")


@dataclass(frozen=True)
class SolverOptions:
    """How the team solves its systems: the two-level ``preconditioner`` (module docstring) and the
    ``precision`` of the vectors exchanged every CG iteration and of Z's separator rows — ``single``
    rounds them to float32 at the sender, which computes with the rounded values too, so the
    agents apply the same operator and only the preconditioner is perturbed (by 6e-8 relative)."""

    preconditioner: str = "deflated"
    precision: str = "single"

    def __post_init__(self) -> None:
        if self.preconditioner not in PRECONDITIONERS or self.precision not in PRECISIONS:
            raise ValueError(f"solver options: preconditioner in {PRECONDITIONERS}, precision in {PRECISIONS}")


class BlockSolver:
    """``H_AA⁻¹`` of the agent's block (CHOLMOD, symbolic analysis once, refactorised per system).

    H_AA is positive definite in a connected team (every group of own poses meets a foreign pose
    or the anchor, :func:`swarmpose.problem.local_graph.build_local_graph`).  Should rounding make a pivot
    non-positive, a ridge of 1e-12·max|H_AA| is added: D⁻¹ is only the preconditioner, and any
    symmetric positive definite one leaves CG's solution exact.
    """

    def __init__(self) -> None:
        self._factor: SparseCholesky | None = None

    def factorise(self, own: sp.csr_matrix) -> None:
        if own.shape[0] == 0:
            self._factor = None
            return
        try:
            self._factor = SparseCholesky(own) if self._factor is None else self._factor.refactor(own)
        except NotPositiveDefiniteError:
            ridge = sp.identity(own.shape[0], format="csr") * (1e-12 * abs(own).max())
            self._factor = SparseCholesky((own + ridge).tocsr())

    def solve(self, r: np.ndarray) -> np.ndarray:
        return self._factor.solve(r) if self._factor is not None else np.zeros_like(r)


def _stack(parts: list[np.ndarray], w: int) -> np.ndarray:
    """Every agent's coarse contribution, in team order, as the team's coarse vector ``(Σm, w)``."""
    return np.concatenate([v.reshape(v.size // w, w) for v in parts])


def _total(parts: list[np.ndarray], at: int, w: int) -> np.ndarray:
    """The exactly rounded sum over agents of the w numbers at ``at`` of every contribution."""
    return np.array([math.fsum(float(v[at + col]) for v in parts) for col in range(w)])


def _ratio(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.divide(a, b, out=np.zeros_like(a), where=b > 0)


def _settled(decreases: list[np.ndarray], relative: float, absolute: float) -> bool:
    """Whether, in every column, the last ``CG_WINDOW`` model decreases sum to at most
    ``max(relative·(all of them), absolute)`` (:func:`pcg`, stopping)."""
    return len(decreases) > CG_WINDOW and bool(np.all(np.sum(decreases[-CG_WINDOW:], 0) <= np.maximum(
        relative * np.sum(decreases, 0), absolute)))


def _coarse_start(coarse: Coarse, rhs: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Deflated CG's start ``x₀ = Z E⁻¹ c`` (c = Zᵀb) and its residual ``b − Hx₀``, this agent's rows."""
    u = coarse.solve(c)
    return coarse.own(u), rhs - coarse.HZ @ u[coarse.columns]


def pcg(layout: Layout, system: LocalSystem, block: BlockSolver, coarse: Coarse, rhs: np.ndarray,
        absolute: float = 0.0, relative: float = CG_RELATIVE, max_iterations: int = CG_MAX_ITERATIONS,
        options: SolverOptions = SolverOptions()) -> Program[tuple[np.ndarray, int]]:
    """Solve ``H x = rhs`` (the agent's rows ``rhs (size, w)``, w columns at once) by two-level CG;
    returns the agent's rows of x and the iteration count.

    Chronopoulos–Gear ordering, so that an iteration costs one exchange (the separator rows of
    ``y = D⁻¹r``, for Hy) and one gather (rᵀy, yᵀHy, yᵀq, Zᵀ(Hy) and last iteration's exact
    rᵀz, pᵀq from every agent).  Deflated: ``u = E⁻¹ZᵀHy``, ``z = y − Zu``, ``Hz = Hy − (HZ)u``
    (the agent's rows of HZ, no communication), and rᵀz = rᵀy, zᵀHz = yᵀHy − uᵀZᵀHy, zᵀq = yᵀq
    (Zᵀr = 0, Zᵀq = 0).  Additive: z = y = D⁻¹r + ZE⁻¹c with the coarse residual c = Zᵀr,
    gathered once and then following r (c ← c − αZᵀq, Zᵀq ← ZᵀHz + βZᵀq).  Either way
    q = Hp follows from q ← Hz + βq and pᵀq = zᵀHz + 2β zᵀq + β² pᵀq (H symmetric).

    Stopping.  Iteration k lowers the quadratic model by ``½ (rᵀz)² / pᵀq`` (per column); the sum of
    the last ``CG_WINDOW`` of these estimates the energy of the error left (Hestenes–Stiefel).  The
    solve stops when, for every column, it is ≤ ``max(relative·(decrease so far), absolute)``;
    the decrease so far counts the coarse start's, ``½ x₀ᵀHx₀ = ½ x₀ᵀb``.  The coarse terms of α
    and β are computed by every agent from the same numbers; the decision uses only the agents'
    own parts of rᵀz and pᵀq (and x₀ᵀb), gathered one iteration late and summed with fsum, so
    every agent stops at the same iteration whatever its LAPACK."""
    w = rhs.shape[1]
    deflated = options.preconditioner == "deflated"
    parts: Gathered = yield Gather((coarse.Z.T @ rhs).ravel(), size=lambda a: coarse.sizes[a] * w)
    c = _stack(parts, w)
    x, r = _coarse_start(coarse, rhs, c) if deflated else (np.zeros_like(rhs), rhs.copy())
    p, q, Cq = np.zeros_like(r), np.zeros_like(r), np.zeros_like(c)
    # the first gather's late parts: x₀ᵀb, twice the model decrease of the coarse start (x₀ᵀHx₀ = x₀ᵀb)
    pq, rz_old, late = np.zeros(w), np.zeros(w), np.concatenate([np.sum(x * rhs, 0), np.zeros(w)])
    decreases: list[np.ndarray] = []
    iterations = 0
    while iterations < max_iterations:
        iterations += 1
        y = block.solve(r) if deflated else block.solve(r) + coarse.own(coarse.solve(c))
        if options.precision == "single":
            y = single(y)
        received: Exchanged = yield Exchange(layout.separator_rows(y), precision=options.precision)
        Hy = system.own @ y + system.cross @ layout.foreign_vector(received, w)
        parts = yield Gather(np.concatenate([np.sum(r * y, 0), np.sum(y * Hy, 0), np.sum(y * q, 0), late,
                                             (coarse.Z.T @ Hy).ravel()]), size=lambda a: (5 + coarse.sizes[a]) * w)
        rz_late, pq_late = _total(parts, 3 * w, w), _total(parts, 4 * w, w)
        decreases.append(0.5 * (_ratio(rz_late**2, pq_late) if iterations > 1 else rz_late))
        stop = _settled(decreases, relative, absolute)
        rz, zw, zq = _total(parts, 0, w), _total(parts, w, w), _total(parts, 2 * w, w)
        Cy = _stack([v[5 * w:] for v in parts], w)
        z, Hz = y, Hy
        if deflated:
            u = coarse.solve(Cy)
            z, Hz, zw = y - coarse.own(u), Hy - coarse.HZ @ u[coarse.columns], zw - np.sum(u * Cy, 0)
        beta = _ratio(rz, rz_old)
        p, q, Cq = z + beta * p, Hz + beta * q, Cy + beta * Cq
        pq = zw + 2.0 * beta * zq + beta**2 * pq
        alpha = _ratio(rz, pq)
        late = np.concatenate([np.sum(r * z, 0), np.sum(p * q, 0)])
        x, r = x + alpha * p, r - alpha * q
        c = c - alpha * Cq
        if stop or (iterations > 1 and bool(np.all(rz_late <= 0))):
            break
        rz_old = rz
    return x, iterations


class TeamSolver:
    """The team's solver for one family of systems (one block size): the agent's
    :class:`SystemBuilder`, its block factor, and the coarse space — built for every system
    (deflated), or at the first and kept (additive: a preconditioner only has to stay fixed
    within a solve)."""

    def __init__(self, layout: Layout, team: list[int], first: int, most: int,
                 options: SolverOptions = SolverOptions()) -> None:
        self.layout, self.team, self.first, self.most, self.options = layout, team, first, most, options
        self.builder = SystemBuilder(layout)
        self.block = BlockSolver()
        self.coarse: Coarse | None = None

    def solve(self, jacobian: np.ndarray, weight: np.ndarray, residual: np.ndarray, absolute: float = 0.0,
              relative: float = CG_RELATIVE) -> Program[tuple[np.ndarray, int]]:
        """The agent's rows of the least-squares step ``−H⁻¹g`` of measurements with Jacobians
        ``(m, b', 2b)``, weights and residuals ``(m, b'[, w])``; returns ``(step (size, w), iterations)``."""
        system = self.builder.system(jacobian, weight)
        rhs = -self.builder.gradient(jacobian, weight, residual)
        self.block.factorise(system.own)
        if self.coarse is None or self.options.preconditioner == "deflated":
            self.coarse = yield from coarse_space(self.layout, system, self.team, self.first, self.most,
                                                  self.options.precision)
        return (yield from pcg(self.layout, system, self.block, self.coarse, rhs, absolute, relative,
                               options=self.options))
