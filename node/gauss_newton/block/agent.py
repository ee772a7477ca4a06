"""The block method of the ``gauss-newton`` estimator, one agent: distributed chordal
initialisation, then block Gauss–Newton, driven by the state messages of its neighbour agents.
Transport-free.

Phases, in order (``BlockOptions.init = "chordal"``; with ``"given"`` the agent starts in the last):

* ``rotation`` — chordal sweeps on the relaxed rotations (:meth:`DistributedChordal.rotation_step`);
* ``translation`` — positions (13) sweeps with the projected rotations;
* ``gauss-newton`` — block Gauss–Newton steps (:class:`swarmpose.gauss_newton.block.step.BlockGaussNewton`).

Settling.  A step is *settled* when it changed the block by at most ``rotation_tolerance`` or
``translation_tolerance`` (scale-free, :mod:`swarmpose.gauss_newton.block.chordal`) in an initialisation phase, or
lowered the local cost by at most ``settled_decrease``·f_A in ``gauss-newton`` — and every
neighbour had published a newer version since the agent's previous step: a step that only
repeats the last one with the same neighbour values would look settled (with ω = 1 a repeated
sweep does not move at all).  The start only has to lie in the basin of the optimum, and
Gauss–Newton moves positions as well as the sweeps do, so the thresholds are loose (DGS stops at
1e-1): 1e-1 for the positions, which tighter only costs rounds; 1e-4 for the rotations — 1e-2
left sphere_bignoise_vertex3 in 16 blocks in a local minimum 18 % above the optimum, and 1e-3,
enough for serial updates, stopped the sweeps of torus3D in 16 blocks under delays of half an
update period early enough for one 130 % above (``docs/distributed.md``).

Switching is decided locally: after a step, an agent leaves an initialisation phase when that
step was settled **and** the latest message of every neighbour is settled in the same phase or
comes from a later one — no agent leaves a sweep while its neighbours' values still move — or
after ``max_init_steps`` steps in the phase whatever the neighbours say (it never waits forever).
Messages of any phase serve any phase: a neighbour still in ``rotation`` provides ``project(M)``
and its initial ``t``, one further on its rotations; the relaxed ``M`` of a neighbour is only
taken from its ``rotation`` messages, so the chordal sweeps keep the centralized fixed point.

Relaxation and order.  Each update takes ω times the block solve (sweeps) or tries ω times the
Gauss–Newton step first (``relaxation``).  ω = 1 converged under every asynchrony measured
(delays up to two update periods, 10 % of the messages lost).  ω ≈ 1.8 (block successive
over-relaxation) needs 2–7× fewer rounds on the shared datasets, but only when every update sees
its neighbours' current values: with stale ones the sweeps diverge and the Gauss–Newton phase
stalls.  ``ordered`` makes that so without a clock: :meth:`may_step` lets an
agent take its step r + 1 only once its lower-id neighbours have published step r + 1 and its
higher-id ones step r — asynchronous Gauss–Seidel in id order, neighbours never concurrent.

Messages (:class:`~swarmpose.gauss_newton.messages.PoseState`): sender ``id``, version ``k`` (its
number of updates; receivers keep the
newest and drop older or repeated ones; the precedence rule reads it), phase, settled flag, and
for the separator poses the receiver needs — ids, t ``(s, d)`` and a ``(s, d, d)`` matrix: ``M``
in ``rotation``, ``R`` afterwards — 12 float64 per pose in 3-D.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.gauss_newton.block.chordal import DistributedChordal
from swarmpose.gauss_newton.block.step import SETTLED_DECREASE, BlockGaussNewton, StepReport
from swarmpose.gauss_newton.messages import PoseState
from swarmpose.gauss_newton.options import INITS
from swarmpose.gauss_newton.phases import GAUSS_NEWTON, PHASES, ROTATION, TRANSLATION
from swarmpose.geometry.rotation import project
from swarmpose.problem.graph import PoseGraph
from swarmpose.problem.local_graph import LocalGraph

# Settling thresholds of the chordal rotation and position sweeps (module docstring).
ROTATION_TOLERANCE = 1e-4
TRANSLATION_TOLERANCE = 1e-1
MAX_INIT_STEPS = 500
# Relaxation ω (module docstring): 1 is safe with stale values; block SOR, best measured at 1.8,
# needs current ones (``ordered``, or a serial schedule).
RELAXATION = 1.0
SOR_RELAXATION = 1.8


def gauss_seidel_turn(agent: int, steps: int, versions: Mapping[int, int]) -> bool:
    """Whether ``agent``, after ``steps`` steps, may take the next one: every lower-id neighbour has
    published version ≥ steps + 1 and every higher-id one version ≥ steps (``versions``: each
    neighbour's latest) — asynchronous Gauss–Seidel in agent-id order (:meth:`BlockAgent.may_step`)."""
    return all(v >= (steps + 1 if a < agent else steps) for a, v in versions.items())


@dataclass(frozen=True)
class BlockOptions:
    """Initialisation (``chordal`` | ``given``: start Gauss–Newton from the scenario's estimate),
    the settling thresholds of the module docstring, the relaxation ω ∈ (0, 2) of every update —
    ω > 1 is block successive over-relaxation, ω = ½ the damping synchronous (Jacobi) updates
    need — and ``ordered``: whether the agent follows the Gauss–Seidel precedence rule of
    :meth:`BlockAgent.may_step` (module docstring)."""

    init: str = "chordal"
    rotation_tolerance: float = ROTATION_TOLERANCE
    translation_tolerance: float = TRANSLATION_TOLERANCE
    max_init_steps: int = MAX_INIT_STEPS
    settled_decrease: float = SETTLED_DECREASE
    relaxation: float = RELAXATION
    ordered: bool = False

    def check(self) -> None:
        if self.init not in INITS:
            raise SwarmposeError(f"unknown initialisation {self.init!r}; expected one of {', '.join(INITS)}")
        if not min(self.rotation_tolerance, self.translation_tolerance) > 0 or not self.settled_decrease >= 0:
            raise SwarmposeError("the init tolerances must be > 0 and the settled decrease ≥ 0")
        if self.max_init_steps < 1:
            raise SwarmposeError(f"max init steps must be ≥ 1, got {self.max_init_steps}")
        if not 0.0 < self.relaxation < 2.0:
            raise SwarmposeError(f"relaxation must be in (0, 2), got {self.relaxation}")


class ForeignPoses:
    """The latest separator values received, aligned with ``local.foreign``, and each neighbour's
    latest version, phase and settled flag."""

    def __init__(self, local: LocalGraph) -> None:
        d, q = local.dimension, local.q
        self.local = local
        self.t = np.full((q, d), np.nan)
        self.R = np.full((q, d, d), np.nan)
        self.M = np.full((q, d, d), np.nan)
        self.version = dict.fromkeys(local.neighbours, -1)
        self.phase = dict.fromkeys(local.neighbours, ROTATION)
        self.settled = dict.fromkeys(local.neighbours, False)

    def receive(self, msg: PoseState) -> bool:
        """Store a message unless it is from a non-neighbour, of no known phase, or not newer (by its
        version ``k``); True if stored."""
        if msg.id not in self.version or msg.phase not in PHASES or msg.k <= self.version[msg.id]:
            return False
        slots = self.local.foreign_slots(msg.ids)
        keep = slots >= 0
        slots, t, R = slots[keep], np.asarray(msg.t)[keep], np.asarray(msg.R)[keep]
        self.t[slots] = t
        if msg.phase == ROTATION:
            self.M[slots] = R
            self.R[slots] = project(R)
        else:
            self.R[slots] = R
            unset = np.isnan(self.M[slots, 0, 0])
            self.M[slots[unset]] = R[unset]
        self.version[msg.id] = msg.k
        self.phase[msg.id] = msg.phase
        self.settled[msg.id] = msg.settled
        return True

    @property
    def complete(self) -> bool:
        """Every neighbour has been heard from at least once."""
        return all(v >= 0 for v in self.version.values())

    def settled_in(self, phase: str) -> bool:
        """Every neighbour's latest message is settled in ``phase`` or from a later phase."""
        rank = PHASES.index(phase)
        return all(PHASES.index(self.phase[a]) > rank or (self.phase[a] == phase and self.settled[a])
                   for a in self.version)


@dataclass(frozen=True)
class AgentStep:
    """What one :meth:`BlockAgent.step` did: the phase it ran in, the block change (init
    phases) or the Gauss–Newton report, whether it was settled, and the phase it is in now."""

    phase: str
    settled: bool
    change: float | None
    report: StepReport | None
    now: str


class BlockAgent:
    """One agent of the ``gauss-newton`` estimator (module docstring).

    Use: send :meth:`message` to the neighbours at start-up, :meth:`receive` every message,
    :meth:`step` whenever :meth:`may_step`, and send :meth:`message` after each step (and again
    now and then: lost messages are only replaced by newer ones).  :attr:`phase`,
    :attr:`settled` and :attr:`version` are what the messages carry; :meth:`estimate` gives all
    own poses.
    """

    def __init__(self, local: LocalGraph, options: BlockOptions = BlockOptions()) -> None:
        options.check()
        self.local, self.options = local, options
        self.foreign = ForeignPoses(local)
        self.version = 0
        self.settled = False
        self._phase_steps = 0
        self._used: dict[int, int] = {}
        self._init: DistributedChordal | None = None
        self._gn: BlockGaussNewton | None = None
        if options.init == "chordal":
            self.phase = ROTATION
            self._init = DistributedChordal(local, local.initial_t, local.initial_R)
        else:
            self.phase = GAUSS_NEWTON
            self._gn = BlockGaussNewton(local, local.initial_t, local.initial_R, options.settled_decrease)

    @property
    def agent(self) -> int:
        return self.local.agent

    @property
    def ready(self) -> bool:
        """Every neighbour has sent at least one message (needed before the first step)."""
        return self.foreign.complete

    def may_step(self) -> bool:
        """Whether the next step may be taken now: :attr:`ready` and, when ``options.ordered``, the
        Gauss–Seidel precedence rule — step r + 1 (r = :attr:`version`) waits until every
        lower-id neighbour has published version ≥ r + 1 and every higher-id one version ≥ r.

        Then neighbours never step concurrently and each step uses values computed from the
        agent's current ones: the asynchronous run is exactly Gauss–Seidel in agent-id order
        (non-neighbours still step in parallel), so the global cost never rises and over-relaxation
        is safe; the price is waiting for the slower neighbours.
        """
        if not self.ready:
            return False
        if not self.options.ordered:
            return True
        return gauss_seidel_turn(self.agent, self.version, self.foreign.version)

    def receive(self, msg: PoseState) -> bool:
        """Take a neighbour's message (older or repeated versions are ignored); True if stored."""
        return self.foreign.receive(msg)

    def _payload(self) -> tuple[np.ndarray, np.ndarray]:
        """The own ``(t, matrix)`` the messages carry in the current phase."""
        if self._gn is not None:
            return self._gn.t, self._gn.R
        assert self._init is not None
        if self.phase == ROTATION:
            return self._init.t, self._init.M
        assert self._init.R is not None  # the translation phase starts with finish_rotations()
        return self._init.t, self._init.R

    def message(self, for_agent: int | None = None) -> PoseState:
        """The state message for neighbour ``for_agent`` (its separator poses), or with ``None`` one
        message with the union of all neighbours' separators (a broadcast; receivers keep their ids)."""
        if for_agent is None:
            ids = np.unique(np.concatenate([np.zeros(0, np.int64), *self.local.sends.values()]))
        else:
            ids = self.local.sends[for_agent]
        slots = self.local.own_slots(ids)
        t, M = self._payload()
        return PoseState(id=self.agent, k=self.version, phase=self.phase, settled=self.settled, ids=ids,
                         t=t[slots].copy(), R=M[slots].copy())

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """Current own ``(t, R)`` with rotations (the relaxed blocks projected during ``rotation``)."""
        t, M = self._payload()
        if self.phase == ROTATION:
            M = np.where(self.local.anchored[:, None, None], M, project(M))
        return t.copy(), M.copy()

    def step(self, scale: float = 1.0) -> AgentStep:
        """One update of the current phase with the latest foreign values, then the switching rule.

        The update is ``ω·scale`` of the block solve in the sweeps, and ``ω·scale`` is the first
        step length tried in Gauss–Newton (ω = ``options.relaxation``); ``scale`` ∈ (0, 1] is the
        caller's extra damping (e.g. the runtime's for old neighbour values).
        """
        if not self.ready:
            raise SwarmposeError(f"agent {self.agent} has not heard from every neighbour yet")
        if not 0.0 < scale <= 1.0:
            raise SwarmposeError(f"step scale must be in (0, 1], got {scale}")
        scale = self.options.relaxation * scale
        f = self.foreign
        phase, change, report = self.phase, None, None
        if phase == GAUSS_NEWTON:
            assert self._gn is not None
            report = self._gn.step(f.t, f.R, scale)
            settled = report.settled
        else:
            assert self._init is not None
            if phase == ROTATION:
                change = self._init.rotation_step(f.M, scale)
                settled = change <= self.options.rotation_tolerance
            else:
                change = self._init.translation_step(f.t, f.R, scale)
                settled = change <= self.options.translation_tolerance
        fresh = all(v > self._used.get(a, -1) for a, v in f.version.items())
        self._used = dict(f.version)
        self.version += 1
        self._phase_steps += 1
        self.settled = settled = settled and fresh
        done = settled and f.settled_in(phase)
        if phase != GAUSS_NEWTON and (done or self._phase_steps >= self.options.max_init_steps):
            self._advance()
        return AgentStep(phase, settled, change, report, self.phase)

    def restore(self, own: PoseState) -> None:
        """Continue a Gauss–Newton phase from all own poses saved earlier (a restart with a state
        file): the poses, the version, and the phase; it is not settled until it steps again."""
        slots = self.local.own_slots(own.ids)
        t, R = self.local.initial_t.copy(), self.local.initial_R.copy()
        t[slots], R[slots] = own.t, own.R
        self._init = None
        self._gn = BlockGaussNewton(self.local, t, R, self.options.settled_decrease)
        self.phase, self.version, self.settled, self._phase_steps = GAUSS_NEWTON, own.k, False, 0

    def reweight(self, graph: PoseGraph) -> None:
        """Continue the Gauss–Newton phase from the current poses on ``graph``: the local graph's
        measurements with other weights κ, τ (the robust outer loop's, :mod:`swarmpose.gauss_newton.robust`)."""
        if self._gn is None:
            raise SwarmposeError(f"agent {self.agent} is not in the Gauss–Newton phase yet")
        self._gn = BlockGaussNewton(replace(self.local, graph=graph), self._gn.t, self._gn.R,
                                    self.options.settled_decrease)

    def _advance(self) -> None:
        assert self._init is not None
        if self.phase == ROTATION:
            self._init.finish_rotations()
            self.phase = TRANSLATION
        else:
            assert self._init.R is not None
            self._gn = BlockGaussNewton(self.local, self._init.t, self._init.R, self.options.settled_decrease)
            self.phase = GAUSS_NEWTON
        self._phase_steps = 0
        self.settled = False
