"""GNC's outer loop run by the team of block Gauss–Newton agents: ``--robust gnc-tls``.

The centralized GNC-TLS (:mod:`swarmpose.pgo.robust`) alternates a weighted PGO with the closed-form
weight update of the TLS surrogate while μ grows by :data:`~swarmpose.pgo.robust.MU_STEP`, then
fixes the binary set by ``w = [r² ≤ c̄²]``.  Here every agent runs the same loop on its share, in
*stages* counted alike by all agents (the stage travels with the state message):

* stage 0 — the plain block method (:class:`~swarmpose.gauss_newton.block.agent.BlockAgent`),
  chordal start included, until its Gauss–Newton steps have converged locally;
* stage 1 — each agent's largest residual ``r²`` over the measurements it decides (and does not
  trust) is spread by max-consensus; when it has crossed the team, every agent holds ``r²_max``:
  none above c̄² ends the run with every weight 1 (the plain result), otherwise
  ``μ₀ = c̄²/(2r²_max − c̄²)`` (:func:`~swarmpose.pgo.robust.initial_mu`);
* stage s ≥ 2 — one weight update: on entering it each agent gives the measurements it decides
  (:class:`~swarmpose.gauss_newton.robust.ledger.Ledger`) the weight
  :func:`~swarmpose.pgo.robust.tls_weights` of their residual at μ, takes its neighbours' decisions
  for the others from their messages, and runs block Gauss–Newton on the reweighted local graph.
  Whether its decided weights are all 0 or 1 and unchanged is spread by min-consensus (AND).  If
  the whole team's were, the GNC path has ended and the next stages use ``μ = ∞``
  (``w = [r² ≤ c̄²]``, the centralized binary descent) until that set is unchanged team-wide:
  the run is *done* and the agents keep stepping with those weights.  Otherwise μ ← 1.4μ.

Leaving a stage.  An agent is *ready* in stage s when its last Gauss–Newton step lowered its local
cost by at most :data:`STAGE_DECREASE` of it (or it took :data:`MAX_STAGE_STEPS` steps in the stage),
it holds every neighbour's stage-s weights, and (s ≥ 1) its flooded value covers the whole team.
It leaves s when it is ready and every neighbour's latest message is ready in s or from a later
stage — so neighbours are never more than one stage apart, and each message also carries the
previous stage's weights and final flooded value for a neighbour one stage behind.

Flooding.  A flooded value carries the number of hops h it is known to cover: an agent combines
its value with its neighbours' and sets h ← max(h, 1 + min over neighbours of theirs), so its value
is the max (min) over every agent within h hops.  The team has N agents (its list is known), so a
diameter ≤ N − 1: at h ≥ N − 1 the value is the team's, identical at every agent — which is why
every agent takes the same decisions (done, descent, μ) at the end of each stage.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.gauss_newton.block.agent import AgentStep, BlockAgent, BlockOptions
from swarmpose.gauss_newton.messages import PoseState, RobustFields
from swarmpose.gauss_newton.phases import GAUSS_NEWTON
from swarmpose.gauss_newton.robust.ledger import Ledger
from swarmpose.pgo.robust import (
    GNC_TLS,
    MAX_DESCENT,
    MAX_OUTER,
    MU_STEP,
    RobustOptions,
    default_threshold,
    initial_mu,
    residuals,
    tls_weights,
    weighted_graph,
)
from swarmpose.problem.local_graph import LocalGraph

# A stage's block Gauss–Newton has converged locally when a step lowers the local cost by at most
# this fraction of it; it counts as converged after MAX_STAGE_STEPS steps in the stage anyway.
STAGE_DECREASE = 1e-6
MAX_STAGE_STEPS = 20
# The descent's solves from chordal are run closer to convergence (their residuals decide the set).
DESCENT_DECREASE = 1e-8
MAX_DESCENT_STEPS = 1000
PLAIN, FLOOD = 0, 1


@dataclass(frozen=True)
class TeamRobust:
    """What every agent of a robust team shares: the options (loss ``gnc-tls`` only) and N."""

    options: RobustOptions
    team_size: int

    def check(self) -> None:
        if self.options.loss != GNC_TLS:
            raise SwarmposeError(f"the gauss-newton estimator runs --robust {GNC_TLS} only, got {self.options.loss!r}")
        if self.team_size < 1:
            raise SwarmposeError(f"the team size must be ≥ 1, got {self.team_size}")


class RobustBlockAgent:
    """One agent of the robust block method (module docstring); used as a
    :class:`~swarmpose.gauss_newton.block.agent.BlockAgent` is (receive, step, message)."""

    def __init__(self, local: LocalGraph, options: BlockOptions, robust: TeamRobust) -> None:
        robust.check()
        self.inner = BlockAgent(local, options)
        self.local, self.block_options, self.options = local, options, robust.options
        self.ledger = Ledger(local, robust.options.trust_odometry)
        c2 = robust.options.threshold
        self.c2 = default_threshold(local.dimension, robust.options.confidence) if c2 is None else float(c2)
        self.diameter = robust.team_size - 1
        self.stage, self.ready, self.done, self.descent = PLAIN, False, False, False
        self.value, self.hops, self.previous, self.mu, self.updates = 0.0, 0, 0.0, 0.0, 0
        self.w = np.ones(local.graph.m)
        self._wp = np.ones(local.graph.m)
        self._applied = np.ones(local.graph.m)
        self._heard: dict[int, RobustFields] = {}
        self._latest: dict[int, PoseState] = {}
        self._epoch = 0
        self._stage_steps = 0
        self._pending = False

    @property
    def agent(self) -> int:
        return self.local.agent

    @property
    def _restarts(self) -> bool:
        """Whether the descent solves from the chordal start: only with trusted odometry, whose
        weight-1 chain keeps the kept graph connected — the block sweeps of the chordal start do not
        converge across measurements of weight ≈ WEIGHT_FLOOR (a warm start is used otherwise)."""
        return self.options.trust_odometry

    @property
    def phase(self) -> str:
        return self.inner.phase

    @property
    def version(self) -> int:
        return self.inner.version

    def may_step(self) -> bool:
        return self.inner.may_step()

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        return self.inner.estimate()

    def receive(self, msg: PoseState) -> bool:
        """Keep a neighbour's newest message (by version) and its robust fields; its poses go to the
        inner agent unless they are older than its last chordal restart (a stage before it)."""
        if msg.id not in self.local.receives:
            return False
        old = self._latest.get(msg.id)
        if old is not None and msg.k <= old.k:
            return False
        self._latest[msg.id] = msg
        if msg.robust is not None:
            self._heard[msg.id] = msg.robust
        if msg.robust is None or msg.robust.stage >= self._epoch:
            self.inner.receive(msg)
        return True

    def fields(self, rows: np.ndarray) -> RobustFields:
        """This agent's robust fields with the weights of local measurements ``rows``."""
        return RobustFields(stage=self.stage, ready=self.ready, done=self.done, value=self.value, hops=self.hops,
                            previous=self.previous, wi=self.ledger.gi[rows], wj=self.ledger.gj[rows],
                            w=self.w[rows], wp=self._wp[rows])

    def message(self, for_agent: int | None = None) -> PoseState:
        """The inner state message with the robust fields (weights of the separators decided here:
        those with ``for_agent``, or all of them)."""
        rows = self.ledger.separators if for_agent is None else self.ledger.sent[for_agent]
        msg = self.inner.message(for_agent)
        return PoseState(id=msg.id, k=msg.k, phase=msg.phase, settled=msg.settled, ids=msg.ids, t=msg.t, R=msg.R,
                         robust=self.fields(rows))

    def decided(self) -> RobustFields:
        """The robust fields with every measurement this agent decides (the observer's report)."""
        return self.fields(np.flatnonzero(self.ledger.mine))

    def step(self, scale: float = 1.0) -> AgentStep:
        """Take the neighbours' weights, one inner step on the weighted graph, flood, and advance
        the stage when the agent and its neighbours are ready (module docstring).  The step's
        ``settled`` is: the run is done and this step converged locally."""
        self._take_weights()
        if not np.array_equal(self.w, self._applied):
            if self.inner.phase == GAUSS_NEWTON and self._epoch < self.stage:
                self.inner.reweight(weighted_graph(self.local.graph, self.w))
                self._applied = self.w.copy()
            else:  # a neighbour's decision of this stage came after the chordal restart
                self._restart()
        if not self.inner.may_step():
            return AgentStep(self.inner.phase, False, None, None, self.inner.phase)
        done = self.inner.step(scale)
        report = done.report
        converged = False
        if report is not None:
            self._stage_steps += 1
            tolerance, cap = (DESCENT_DECREASE, MAX_DESCENT_STEPS) if self.descent else (STAGE_DECREASE,
                                                                                          MAX_STAGE_STEPS)
            converged = (report.cost_before - report.cost_after <= tolerance * report.cost_before
                         or self._stage_steps >= cap)
        if self.stage >= FLOOD and not self.done:
            self._flood()
        self.ready = converged and not self._pending and (self.stage == PLAIN or self.hops >= self.diameter)
        if self.ready and not self.done and self._neighbours_ready():
            self._advance()
        return AgentStep(done.phase, self.done and converged, done.change, report, done.now)

    def _take_weights(self) -> None:
        """Copy the neighbours' decisions of this stage (the previous-stage list of one ahead)."""
        self._pending = False
        for b in self.local.neighbours:
            heard = self._heard.get(b)
            if heard is None or heard.stage < self.stage:
                self._pending |= self.stage > FLOOD and self.ledger.awaited[b]
                continue
            weights = heard.w if heard.stage == self.stage else heard.wp
            slots = self.ledger.slots(heard.wi, heard.wj)
            keep = slots >= 0
            self.w[slots[keep]] = weights[keep]

    def _flood(self) -> None:
        """One max- (stage 1) or min- (later stages) consensus step with hop count (module docstring)."""
        combine = max if self.stage == FLOOD else min
        reach = self.diameter
        for b in self.local.neighbours:
            heard = self._heard.get(b)
            if heard is None or heard.stage < self.stage:
                reach = -1
                continue
            value, hops = (heard.value, heard.hops) if heard.stage == self.stage else (heard.previous, self.diameter)
            self.value = combine(self.value, value)
            reach = min(reach, hops)
        self.hops = min(self.diameter, max(self.hops, reach + 1))

    def _neighbours_ready(self) -> bool:
        """Every neighbour's latest message is ready in this stage or from a later one."""
        for b in self.local.neighbours:
            heard = self._heard.get(b)
            if heard is None or heard.stage < self.stage or (heard.stage == self.stage and not heard.ready):
                return False
        return True

    def _residuals(self) -> np.ndarray:
        """``r²`` of every local measurement at the current own and latest foreign poses."""
        t, R = self.inner.estimate()
        f = self.inner.foreign
        return residuals(self.local.graph, np.concatenate([t, f.t]), np.concatenate([R, f.R]))

    def _advance(self) -> None:
        """Leave the stage: the team's decision from the flooded value, then the next stage's start."""
        final, stage = self.value, self.stage
        self.previous, self.stage, self._stage_steps, self.ready, self.hops = final, stage + 1, 0, False, 0
        self._wp = self.w.copy()
        if stage == PLAIN:
            r2 = self._residuals()
            free = self.ledger.mine & ~self.ledger.trusted
            self.value = float(r2[free].max()) if free.any() else 0.0
            return
        if stage == FLOOD:
            if final <= self.c2:
                self.done = True
                return
            self.mu = initial_mu(GNC_TLS, final, self.c2)
        elif self.descent and (final >= 1.0 or self.updates >= MAX_OUTER + MAX_DESCENT):
            self.done = True
            return
        elif not self.descent and (final >= 1.0 or self.updates >= MAX_OUTER):
            self.descent = True
            if self._restarts:
                self.value = 0.0  # the GNC weights solved afresh first (the centralized binary descent)
                self.updates += 1
                self._restart()
                return
        elif not self.descent:
            self.mu *= MU_STEP
        self._update_weights()
        if self.descent and self._restarts:
            self._restart()

    def _update_weights(self) -> None:
        """The weights this agent decides for the new stage, and its flag: binary and unchanged."""
        r2 = self._residuals()
        mine, trusted = self.ledger.mine, self.ledger.trusted
        new = np.where(r2 <= self.c2, 1.0, 0.0) if self.descent else tls_weights(r2, self.c2, self.mu)
        new[trusted] = 1.0
        unchanged = bool(np.array_equal(new[mine], self.w[mine]))
        binary = bool(np.all((new[mine] == 0.0) | (new[mine] == 1.0)))
        self.w[mine] = new[mine]
        self.updates += 1
        self.value = 1.0 if unchanged and binary else 0.0

    def _restart(self) -> None:
        """Start the block method afresh on the weighted local graph: distributed chordal, then
        Gauss–Newton (the centralized descent's solve from chordal, not a warm start whose estimate
        an outlier may have bent).  The version goes on (receivers keep the newest); the poses of
        neighbours already in this stage are fed again, older ones are ignored from now on."""
        version = self.inner.version
        graph = weighted_graph(self.local.graph, self.w)
        self.inner = BlockAgent(replace(self.local, graph=graph), replace(self.block_options, init="chordal"))
        self.inner.version = version
        self._applied, self._epoch, self._stage_steps = self.w.copy(), self.stage, 0
        for msg in self._latest.values():
            if msg.robust is not None and msg.robust.stage >= self._epoch:
                self.inner.receive(msg)
