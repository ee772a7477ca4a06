"""The ``two-level`` method of the ``gauss-newton`` estimator: the centralized pipeline — chordal
rotations, positions (13), PS (Algorithm 2) with its line search — run by the agents together,
every linear system solved by two-level conjugate gradients (:mod:`swarmpose.gauss_newton.two_level.pcg`) over
bulk-synchronous neighbour messages (:mod:`swarmpose.gauss_newton.two_level.stages`).  Transport-free.

Why a second method.  The block method (:mod:`swarmpose.gauss_newton.block.agent`) is barrier-free and tolerates
stale values, but converges at the rate λ_min(D⁻¹H): parking-garage (1e-7) stays at gaps of
3e-2–8e-2.  Here each agent holds its rows of the team's normal equations and every step is the
team's exact Gauss–Newton step up to the CG tolerance, so the iterates are PS's.

Stages, all agents in lock-step (same stage count: every decision comes from gathered numbers):

0. gather every agent's neighbour ids: the agent graph, whose relay plan the later gathers use;
1. ``rotation``: exchange the separator values of the relaxed rotations (the initial ones);
   solve the chordal relaxation ``min Σ κ‖X_j − R̃ᵀX_i‖²`` (X = Mᵀ, pose 0 held) for its d
   right-hand sides at once; project onto SO(d);
2. ``translation``: exchange (t, R); solve the positions (13) (pose 0 held at its initial t);
3. ``gauss-newton``: exchange (t, R); gather the team's cost; then repeatedly linearise (the
   agent's rows of PS's system, eqs. (52)/(53), δ = a·sinθ), solve, and try the step with length
   1, ½, … : retract, exchange the candidate separator poses, gather the candidate's cost, accept
   the first length with f_new ≤ f — the cost of the *team* never increases (exactly PS's
   acceptance rule, evaluated on gathered numbers).  Stop when an accepted step lowered f by at
   most ``SETTLED_DECREASE``·f, when no length lowers it, or after ``MAX_OUTER`` steps.

Cost bookkeeping: each agent contributes the measurements whose first pose it owns, so the
gathered parts sum to f.  The block factors and (deflated CG) the coarse space are built for
every linear system, at its linearisation point.  The agents must run through together:
a restarted agent cannot rejoin (the block method can).
"""

from __future__ import annotations

import math

import numpy as np

from swarmpose.gauss_newton.block.step import SETTLED_DECREASE
from swarmpose.gauss_newton.phases import FINISHED, GAUSS_NEWTON, ROTATION, TRANSLATION
from swarmpose.gauss_newton.two_level.coarse import COARSE_FIRST, COARSE_MOST, MODES_MOST
from swarmpose.gauss_newton.two_level.pcg import SolverOptions, TeamSolver
from swarmpose.gauss_newton.two_level.stages import (
    Exchange,
    Exchanged,
    Gather,
    Gathered,
    Program,
    StageMessage,
    StageRunner,
    check_topology,
    relay_plan,
)
from swarmpose.gauss_newton.two_level.system import Layout
from swarmpose.geometry.rotation import project, retract, rotation_dim
from swarmpose.pgo.cost import ISOTROPIC, sesync_cost
from swarmpose.pgo.linearise import linearise
from swarmpose.pgo.ps import MAX_HALVINGS
from swarmpose.problem.graph import PoseGraph
from swarmpose.problem.local_graph import LocalGraph

MAX_OUTER = 100
# A Gauss–Newton solve may stop once CG lowers the model by at most this fraction of f per window.
MODEL_TOLERANCE = 1e-12


class TwoLevelAgent:
    """Agent A of the two-level method: its poses ``t (k, d)``, ``R (k, d, d)`` and its stages.

    ``team``: every agent id (the gathers wait for all of them); ``coarse_first``: the coarse
    modes an agent computes first (default ⌈COARSE_FIRST / team size⌉; it keeps those below
    ``MODE_THRESHOLD``, computing more up to min(⌈COARSE_MOST / team size⌉, MODES_MOST) while
    all are);
    ``init``: ``chordal`` or ``given``; ``options``: how the linear systems are solved
    (:class:`~swarmpose.gauss_newton.two_level.pcg.SolverOptions`).
    """

    def __init__(self, local: LocalGraph, team: list[int], init: str = "chordal",
                 coarse_first: int | None = None, options: SolverOptions | None = None) -> None:
        self.local = local
        self.team = sorted(team)
        d = local.dimension
        self.t = local.initial_t.copy()
        self.R = local.initial_R.copy()
        self.phase = ROTATION if init == "chordal" else GAUSS_NEWTON
        self._first = coarse_first or math.ceil(COARSE_FIRST / len(self.team))
        self._most = max(self._first, min(math.ceil(COARSE_MOST / len(self.team)), MODES_MOST))
        self.cost: float | None = None
        self.costs: list[float] = []  # the team's cost at the Gauss–Newton start and after each accepted step
        self.outer = 0
        self.cg_iterations = 0
        self.solves: list[int] = []
        self.options = options or SolverOptions()
        moving = ~local.anchored
        self._layouts = {name: Layout(local, moving, block) for name, block in
                         (("rotation", d), ("position", 1), ("pose", d + rotation_dim(d)))}
        g = local.graph
        first = g.i < local.k
        self._counted = PoseGraph(dimension=d, n=g.n, i=g.i[first], j=g.j[first], t=g.t[first], R=g.R[first],
                                  kappa=g.kappa[first], tau=g.tau[first])
        self.runner = StageRunner(local, self.team, self._layouts["pose"].separator_ids, self._program(init))

    # -- what the transport calls ----------------------------------------------------------
    def receive(self, msg: StageMessage) -> None:
        self.runner.receive(msg)

    def advance(self) -> bool:
        return self.runner.advance()

    def message(self, full: bool = False) -> StageMessage:
        return self.runner.message(full)

    @property
    def done(self) -> bool:
        return self.runner.done

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        return self.t.copy(), self.R.copy()

    # -- the program -------------------------------------------------------------------------
    def _exchange_values(self, *arrays: np.ndarray) -> Program[list[np.ndarray]]:
        """Send the separator poses' current values; returns the foreign values, same shapes."""
        slots = self._layouts["pose"].separator_slots
        rows = np.concatenate([a[slots].reshape(len(slots), int(np.prod(a.shape[1:]))) for a in arrays], axis=1)
        received: Exchanged = yield Exchange(rows)
        widths = [int(np.prod(a.shape[1:])) for a in arrays]
        foreign = np.zeros((self.local.q, sum(widths)))
        for slots_b, rows_b in received.values():
            foreign[slots_b] = rows_b
        parts = np.split(foreign, np.cumsum(widths)[:-1], axis=1)
        return [p.reshape((self.local.q, *a.shape[1:])) for p, a in zip(parts, arrays, strict=True)]

    def _solve(self, solver: TeamSolver, jacobian: np.ndarray, weight: np.ndarray, residual: np.ndarray,
               absolute: float = 0.0) -> Program[np.ndarray]:
        step, iterations = yield from solver.solve(jacobian, weight, residual, absolute)
        self.cg_iterations += iterations
        self.solves.append(iterations)
        return step

    def _topology(self) -> Program[None]:
        """Gather every agent's neighbour ids, so that the stage runner relays each contribution of
        the later gathers along a few agents only (:func:`~swarmpose.gauss_newton.two_level.stages.relay_plan`)."""
        lists: Gathered = yield Gather(np.array(self.local.neighbours, dtype=np.float64))
        self.runner.plan = relay_plan(self.team, check_topology(self.team, lists))

    def _program(self, init: str) -> Program[None]:
        yield from self._topology()
        if init == "chordal":
            yield from self._chordal_rotations()
            self.phase = TRANSLATION
            yield from self._positions()
            self.phase = GAUSS_NEWTON
        yield from self._gauss_newton()
        self.phase = FINISHED

    def _chordal_rotations(self) -> Program[None]:
        local, g, d = self.local, self.local.graph, self.local.dimension
        layout = self._layouts["rotation"]
        (M_foreign,) = yield from self._exchange_values(self.R)
        X = np.swapaxes(np.concatenate([self.R, M_foreign]), 1, 2)
        Rt = np.swapaxes(g.R, 1, 2)
        jacobian = np.concatenate([-Rt, np.broadcast_to(np.eye(d), (g.m, d, d))], axis=2)
        weight = g.kappa[:, None, None] * np.eye(d)
        residual = X[g.j] - Rt @ X[g.i]
        solver = TeamSolver(layout, self.team, self._first, self._most, self.options)
        step = yield from self._solve(solver, jacobian, weight, residual)
        X_own = X[: local.k]
        X_own[layout.free] += step.reshape(int(layout.free.sum()), d, d)
        self.R = self.R.copy()
        self.R[layout.free] = project(np.swapaxes(X_own[layout.free], 1, 2))

    def _positions(self) -> Program[None]:
        g = self.local.graph
        layout = self._layouts["position"]
        t_foreign, R_foreign = yield from self._exchange_values(self.t, self.R)
        t_all, R_all = np.concatenate([self.t, t_foreign]), np.concatenate([self.R, R_foreign])
        jacobian = np.broadcast_to(np.array([[-1.0, 1.0]]), (g.m, 1, 2))
        weight = g.tau[:, None, None]
        residual = (t_all[g.j] - t_all[g.i] - np.einsum("kab,kb->ka", R_all[g.i], g.t))[:, None, :]
        solver = TeamSolver(layout, self.team, self._first, self._most, self.options)
        step = yield from self._solve(solver, jacobian, weight, residual)
        self.t = self.t.copy()
        self.t[layout.free] += step

    def _team_cost(self, t_all: np.ndarray, R_all: np.ndarray) -> Program[float]:
        parts: Gathered = yield Gather(np.array([sesync_cost(self._counted, t_all, R_all).total]), size=lambda a: 1)
        return math.fsum(float(v[0]) for v in parts)

    def _gauss_newton(self) -> Program[None]:
        d = self.local.dimension
        layout = self._layouts["pose"]
        solver = TeamSolver(layout, self.team, self._first, self._most, self.options)
        t_foreign, R_foreign = yield from self._exchange_values(self.t, self.R)
        t_all, R_all = np.concatenate([self.t, t_foreign]), np.concatenate([self.R, R_foreign])
        self.cost = yield from self._team_cost(t_all, R_all)
        self.costs.append(self.cost)
        for self.outer in range(1, MAX_OUTER + 1):
            lin = linearise(self.local.graph, t_all, R_all, ISOTROPIC)
            step = yield from self._solve(solver, lin.jacobian, lin.weight, lin.residual, MODEL_TOLERANCE * self.cost)
            direction = np.zeros((self.local.k, layout.block))
            direction[layout.free] = step.reshape(int(layout.free.sum()), layout.block)
            length, accepted = 1.0, None
            for _ in range(MAX_HALVINGS + 1):
                t_new, R_new = self.t + length * direction[:, :d], retract(self.R, length * direction[:, d:])
                t_foreign, R_foreign = yield from self._exchange_values(t_new, R_new)
                candidate = np.concatenate([t_new, t_foreign]), np.concatenate([R_new, R_foreign])
                cost = yield from self._team_cost(*candidate)
                if cost <= self.cost:
                    accepted = cost
                    break
                length *= 0.5
            if accepted is None:
                return
            decrease = self.cost - accepted
            self.t, self.R, self.cost = t_new, R_new, accepted
            self.costs.append(accepted)
            t_all, R_all = candidate
            if decrease <= SETTLED_DECREASE * accepted:
                return
