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
  (``w = [r² ≤ c̄²]``, the centralized binary descent) until that set is unchanged team-wide, or
  after :data:`~swarmpose.pgo.robust.MAX_DESCENT` solves (a set may alternate between two, as in the
  centralized descent).  Otherwise μ ← 1.4μ.
* re-admission, the centralized maximum-consensus ladder (:func:`~swarmpose.pgo.robust.solve_robust`,
  ``READMIT_FACTORS``) in two stages a rung: *trial* — each decider puts its rejected measurements
  with ``r² ≤ a·c̄²`` back at weight 1 and the team re-solves; whether none came back is flooded (AND);
  then, if some did, *check* — whether every measurement of the new set the agent decides has
  ``r² ≤ c̄²`` at the re-solved estimate is flooded (AND).  The whole set passes: it is kept, next
  rung; a member fails: every decider goes back to the set before the rung, and the run is *done*
  (the agents keep stepping with those weights); after the last rung, done.

Leaving a stage.  Local convergence only means the team's when it was reached on the neighbours'
current values, so only *fresh* steps count: a step whose every neighbour's latest message is of
stage s or later and has a newer version than at the agent's previous fresh step (a neighbour that
stepped meanwhile; its first stage-s message may still carry poses of stage s − 1, so one fresh step
is not enough).  A fresh step is *converged* when its decrease of the local cost, scaled to a full
step (a step of length ℓ lowers a quadratic by (2ℓ − ℓ²) of the full step's decrease), is at most
:data:`STAGE_DECREASE` of it (the descent: :data:`DESCENT_DECREASE`).  An agent is *ready* in stage s
after :data:`STAGE_STREAK` consecutive converged fresh steps, when it holds every neighbour's stage-s
weights and (s ≥ 1) its flooded value covers the whole team; a fresh step that is not converged
starts the streak again.  A stage whose decrease levels off above that tolerance (slow block
convergence) still ends: after :data:`MAX_STAGE_STEPS` fresh steps, :data:`STAGE_STREAK` consecutive
fresh steps that each lowered the local cost by at most :data:`CAPPED_DECREASE` of it are enough (the
descent's cap is :data:`MAX_DESCENT_STEPS`, and after that many fresh steps any stage ends).  Not the
cap alone: block updates pass through transients in which an agent's decrease grows for a dozen
steps before it falls again, and a stage left there hands the next one weights (and μ₀) of an
estimate far from the stage's solution.  It leaves s when it is ready and every neighbour's latest
message is ready in s or from a later stage — so neighbours are never more than one stage apart,
and each message also carries the previous stage's weights and final flooded value for a neighbour
one stage behind.  Once a neighbour has left s (it saw this agent ready), this agent's readiness is
kept: steps on that neighbour's stage-(s + 1) values would otherwise undo it.

Rounds.  The agents step in Gauss–Seidel rounds in id order, the order of the simulator's
``gauss-seidel`` schedule: every :meth:`~RobustBlockAgent.step` is one round (also one in which the
inner agent may not step, after a chordal restart while it waits for a neighbour's first message),
a message's version ``k`` is its sender's round, and round r + 1 may be taken (:meth:`may_step`) once
every lower-id neighbour has sent round r + 1 and every higher-id one round r.  A lower-id neighbour
cannot go beyond r + 1, nor a higher-id one beyond r, before this agent has taken r + 1, so the
values every round uses are determined: over agent processes the whole run — stage ends, weights,
the set the team ends with — is the simulator's, bit for bit, however late messages arrive, whatever
the machine's load.  The stage rules above can then depend on convergence tests freely: no timing
enters them.  The price is waiting: neighbours never step at once (agents that share no measurement may).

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
from swarmpose.gauss_newton.block.agent import AgentStep, BlockAgent, BlockOptions, gauss_seidel_turn
from swarmpose.gauss_newton.block.step import StepReport
from swarmpose.gauss_newton.messages import PoseState, RobustFields
from swarmpose.gauss_newton.phases import GAUSS_NEWTON
from swarmpose.gauss_newton.robust.ledger import Ledger
from swarmpose.pgo.robust import (
    GNC_TLS,
    MAX_DESCENT,
    MAX_OUTER,
    MU_STEP,
    READMIT_FACTORS,
    RobustOptions,
    default_threshold,
    initial_mu,
    residuals,
    tls_weights,
    weighted_graph,
)
from swarmpose.problem.local_graph import LocalGraph

# A stage's block Gauss–Newton has converged locally when a step lowers the local cost by at most
# this fraction of it; after MAX_STAGE_STEPS fresh steps in the stage, a decrease of at most
# CAPPED_DECREASE of it is enough (module docstring, "Leaving a stage"); after MAX_DESCENT_STEPS
# fresh steps any step is.
STAGE_DECREASE = 1e-6
MAX_STAGE_STEPS = 20
CAPPED_DECREASE = 1e-4
# Converged fresh steps in a row that make an agent ready (module docstring, "Leaving a stage").
STAGE_STREAK = 3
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
        self._descent_from = 0  # the weight updates of the GNC path, once the descent has begun
        self.w = np.ones(local.graph.m)
        self._wp = np.ones(local.graph.m)
        self._applied = np.ones(local.graph.m)
        self._heard: dict[int, RobustFields] = {}
        self._latest: dict[int, PoseState] = {}
        self._epoch = 0
        self._stage_steps = 0
        self._streak = self._calm = 0
        self._counted: dict[int, int] = {}
        self._pending = False
        self.round = 0
        self.rung: int | None = None  # the re-admission rung, once the descent has ended
        self.checking = False
        self._kept = self.w.copy()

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
        """The round: what this agent's messages carry as their version ``k`` (module docstring)."""
        return self.round

    @property
    def settled(self) -> bool:
        return self.inner.settled

    def may_step(self) -> bool:
        """Whether round r + 1 may be taken: every lower-id neighbour's latest message is of round
        r + 1 (or later) and every higher-id one's of round r (module docstring, "Rounds")."""
        if not self._latest.keys() >= set(self.local.neighbours):
            return False
        return gauss_seidel_turn(self.agent, self.round, {b: msg.k for b, msg in self._latest.items()})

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
        return PoseState(id=msg.id, k=self.round, phase=msg.phase, settled=msg.settled, ids=msg.ids, t=msg.t, R=msg.R,
                         robust=self.fields(rows))

    def decided(self) -> RobustFields:
        """The robust fields with every measurement this agent decides (the observer's report)."""
        return self.fields(np.flatnonzero(self.ledger.mine))

    def step(self, scale: float = 1.0) -> AgentStep:
        """One round (call it when :meth:`may_step`): take the neighbours' weights, one inner step on
        the weighted graph, flood, and advance the stage when the agent and its neighbours are ready
        (module docstring).  The step's ``settled`` is: the run is done and this step converged locally."""
        self.round += 1
        self._take_weights()
        if not np.array_equal(self.w, self._applied):
            if self.inner.phase == GAUSS_NEWTON and self._epoch < self.stage:
                self.inner.reweight(weighted_graph(self.local.graph, self.w))
                self._applied = self.w.copy()
            else:  # a neighbour's decision of this stage came after the chordal restart
                self._restart()
        if not self.inner.may_step():
            return AgentStep(self.inner.phase, False, None, None, self.inner.phase)
        fresh = self._fresh()
        done = self.inner.step(scale)
        converged = self._count(done.report, fresh)
        if self.stage >= FLOOD and not self.done:
            self._flood()
        if not (self.ready and self._neighbour_ahead()):
            self.ready = converged and not self._pending and (self.stage == PLAIN or self.hops >= self.diameter)
        if self.ready and not self.done and self._neighbours_ready():
            self._advance()
        return AgentStep(done.phase, self.done and converged, done.change, done.report, done.now)

    def _fresh(self) -> bool:
        """Whether every neighbour's latest message is of this stage or later and newer than at the
        previous fresh step (module docstring); if so, those versions are the ones counted."""
        latest = {b: self._latest.get(b) for b in self.local.neighbours}
        for b, msg in latest.items():
            if (msg is None or msg.robust is None or msg.robust.stage < self.stage
                    or msg.k <= self._counted.get(b, -1)):
                return False
        self._counted = {b: msg.k for b, msg in latest.items() if msg is not None}
        return True

    def _count(self, report: StepReport | None, fresh: bool) -> bool:
        """Count a Gauss–Newton step towards leaving the stage; whether the agent has converged in it:
        :data:`STAGE_STREAK` converged fresh steps in a row, or past the stage's cap as many in a row
        within :data:`CAPPED_DECREASE`, or :data:`MAX_DESCENT_STEPS` fresh steps (module docstring)."""
        if report is None or not fresh:
            return False
        self._stage_steps += 1
        tolerance, cap = (DESCENT_DECREASE, MAX_DESCENT_STEPS) if self.descent else (STAGE_DECREASE, MAX_STAGE_STEPS)
        length = report.length
        full = 0.0 if length <= 0.0 else (report.cost_before - report.cost_after) / (length * (2.0 - length))
        self._streak = self._streak + 1 if full <= tolerance * report.cost_before else 0
        self._calm = self._calm + 1 if full <= CAPPED_DECREASE * report.cost_before else 0
        return (self._streak >= STAGE_STREAK or (self._stage_steps >= cap and self._calm >= STAGE_STREAK)
                or self._stage_steps >= MAX_DESCENT_STEPS)

    def _neighbour_ahead(self) -> bool:
        """Some neighbour's latest message is from a later stage than this agent's."""
        return any(heard.stage > self.stage for b in self.local.neighbours
                   if (heard := self._heard.get(b)) is not None)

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
        self._streak = self._calm = 0
        self._wp = self.w.copy()
        if stage == PLAIN:
            r2 = self._residuals()
            free = self.ledger.mine & ~self.ledger.trusted
            self.value = float(r2[free].max()) if free.any() else 0.0
            return
        if self.rung is not None:
            self._readmission(final)
            return
        if stage == FLOOD:
            if final <= self.c2:
                self.done = True
                return
            self.mu = initial_mu(GNC_TLS, final, self.c2)
        elif self.descent and (final >= 1.0 or self.updates - self._descent_from >= MAX_DESCENT):
            self.rung = 0
            self._trial()
            return
        elif not self.descent and (final >= 1.0 or self.updates >= MAX_OUTER):
            self.descent, self._descent_from = True, self.updates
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

    def _trial(self) -> None:
        """A re-admission rung's first stage: the rejected measurements this agent decides with
        ``r² ≤ a·c̄²`` (a = ``READMIT_FACTORS[rung]``) back at weight 1; flooded (min): none came back."""
        assert self.rung is not None
        r2 = self._residuals()
        self._kept = self.w.copy()
        back = self.ledger.mine & ~self.ledger.trusted & (self.w == 0.0) & (r2 <= READMIT_FACTORS[self.rung] * self.c2)
        self.w[back] = 1.0
        self.checking = False
        self.value = 0.0 if back.any() else 1.0

    def _check(self) -> None:
        """A rung's second stage, at the estimate re-solved with the trial set: flooded (min), every
        measurement of the set this agent decides has ``r² ≤ c̄²``."""
        r2 = self._residuals()
        kept = self.ledger.mine & ~self.ledger.trusted & (self.w == 1.0)
        self.checking = True
        self.value = 1.0 if bool(np.all(r2[kept] <= self.c2)) else 0.0

    def _readmission(self, final: float) -> None:
        """The team's decision at the end of a re-admission stage (module docstring): nothing came back
        or the whole trial set passed — the next rung (after the last: done); something came back —
        check it; a member failed — the set before the rung, done."""
        if final < 1.0 and not self.checking:
            self._check()
            return
        if final < 1.0:
            mine = self.ledger.mine
            self.w[mine] = self._kept[mine]
            self.done = True
            return
        assert self.rung is not None
        self.rung += 1
        if self.rung == len(READMIT_FACTORS):
            self.done = True
            return
        self._trial()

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
        an outlier may have bent).  The rounds go on (receivers keep the newest); the poses of
        neighbours already in this stage are fed again, older ones are ignored from now on."""
        graph = weighted_graph(self.local.graph, self.w)
        self.inner = BlockAgent(replace(self.local, graph=graph), replace(self.block_options, init="chordal"))
        self._applied, self._epoch, self._stage_steps, self._streak, self._calm = self.w.copy(), self.stage, 0, 0, 0
        for msg in self._latest.values():
            if msg.robust is not None and msg.robust.stage >= self._epoch:
                self.inner.receive(msg)
