"""Distributed estimators the agent process can run, behind :class:`swarmpose.runtime.estimator.Estimator`.

``consensus`` is the consensus paper's law (:mod:`swarmpose.consensus.law`): at start-up the agent
processes its raw measurements against its neighbours' (pairwise consistency (19)/(20)),
then every iteration takes one Euler step of (1) with inputs (3b) and (21) (or (3a)).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping

import numpy as np

from swarmpose.consensus import law as consensus
from swarmpose.geometry import so2, so3
from swarmpose.consensus.law import MODES, TRANSLATION_LAWS, Bundle, LocalMeasurements, build_local
from swarmpose.consensus.consistency import CONSISTENCY_OPTIONS
from swarmpose.errors import SwarmposeError
from swarmpose.gauss_newton.block.agent import AgentOptions as GNOptions
from swarmpose.gauss_newton.block.agent import GaussNewtonAgent
from swarmpose.gauss_newton.block.agent import StateMessage as GNMessage
from swarmpose.problem.local import LocalProblem
from swarmpose.gauss_newton.two_level.stages import StageMessage
from swarmpose.problem.local_graph import LocalGraph, local_graph, owners
from swarmpose.problem.scenario import Scenario
from swarmpose.gauss_newton.two_level.agent import TwoLevelAgent
from swarmpose.runtime.wire import (
    MeasurementSet, PoseState, Rejected, StageState, State, decode_pose_state, decode_stage_state, decode_state,
    encode_measurements, encode_pose_measurements, encode_pose_state, encode_stage_state, encode_state,
)

ESTIMATORS = ("consensus", "gauss-newton")
GN_METHODS = ("block", "two-level")

__all__ = ["ESTIMATORS", "GN_METHODS", "MODES", "TRANSLATION_LAWS", "CONSISTENCY_OPTIONS", "ConsensusEstimator",
           "GaussNewtonEstimator", "TwoLevelEstimator", "make_estimator", "make_gauss_newton"]


class ConsensusEstimator:
    """One agent running the consensus law.

    Step size: ``ε_i = 1/(2·max(d_i, max_j d_j))`` over the agent and its neighbours (their
    degrees come with their measurements at start-up) unless given.  This is
    :func:`swarmpose.consensus.law.step_size` with the largest degree the agent can see: every
    agent's self-weight ``1 − ε_i d_i`` stays ≥ ½, the condition for asynchronous
    convergence with stale values; the equilibrium set does not depend on ε.
    """

    def __init__(self, problem: LocalProblem, mode: str = "pose", law: str = "21", consistency: str = "pairwise",
                 step_size: float | None = None) -> None:
        if mode not in MODES or law not in TRANSLATION_LAWS or consistency not in CONSISTENCY_OPTIONS:
            raise SwarmposeError(f"unknown mode/law/consistency {mode}/{law}/{consistency}")
        if mode == "translation" and problem.known_R is None:
            raise SwarmposeError("translation mode holds rotations at their true values; the scenario has no truth")
        if step_size is not None and not step_size > 0:
            raise SwarmposeError(f"--step-size must be positive, got {step_size}")
        self.problem = problem
        self.mode, self.law, self.consistency = mode, law, consistency
        self.eps = step_size
        self._t = problem.initial_t.astype(np.float64).copy()
        if mode == "translation":
            known = problem.known_R
            self._x = so3.log(known) if problem.dimension == 3 else np.array([so2.log(known)])
        else:
            self._x = problem.initial_x.astype(np.float64).copy()
        self.local: LocalMeasurements | None = None
        self._residual = float("nan")
        self.agent = problem.agent
        self.neighbours = problem.neighbours.tolist()
        self.handshake = True
        self.lockstep = False

    def decode_state(self, payload: bytes, key_id: int) -> State | Rejected:
        return decode_state(payload, key_id, self.problem.dimension)

    def state_payload(self, inc: int, k: int, stamp: float) -> bytes:
        return encode_state(self.agent, inc, k, self._t, self._x, stamp)

    def meas_payload(self) -> bytes:
        p = self.problem
        return encode_measurements(p.agent, p.dimension, p.to, p.t, p.R, **self.settings())

    def estimate_payload(self) -> None:
        return None

    def settings(self) -> dict:
        """What the agent announces with its measurements (so peers and observer agree)."""
        return {"estimator": "consensus", "mode": self.mode, "law": self.law, "consistency": self.consistency,
                "known_R": self.problem.known_R if self.mode == "translation" else None}

    def start(self, neighbour_measurements: Mapping[int, MeasurementSet]) -> None:
        p = self.problem
        known = None
        if self.mode == "translation":
            missing = [j for j, m in neighbour_measurements.items() if m.known_R is None]
            if missing:
                raise SwarmposeError(f"agent {p.agent}: neighbours {missing} did not send their known rotation")
            known = {p.agent: p.known_R, **{j: m.known_R for j, m in neighbour_measurements.items()}}
        self.local = build_local(p.agent, Bundle(to=p.to, t=p.t, R=p.R), neighbour_measurements, self.consistency, known)
        if self.eps is None:
            degrees = [self.local.degree] + [len(np.unique(m.to)) for m in neighbour_measurements.values()]
            self.eps = consensus.step_size(max(degrees))

    def resume(self, own_state: State) -> None:
        """Continue from a published estimate; in ``translation`` mode the rotation stays the known one."""
        self._t = own_state.t.copy()
        if self.mode != "translation":
            self._x = own_state.x.copy()

    def step(self, latest: Mapping[int, State], scale: float = 1.0) -> None:
        assert self.local is not None, "start() must run before step()"
        nbrs = self.local.neighbours.tolist()
        t_nb = np.stack([latest[j].t for j in nbrs])
        x_nb = np.stack([latest[j].x for j in nbrs])
        with np.errstate(all="ignore"):
            t_dot, x_dot = consensus.velocities(self.local, self._t, self._x, t_nb, x_nb, self.mode, self.law)
            t_new, x_new = self._t + scale * self.eps * t_dot, self._x + scale * self.eps * x_dot
        self._residual = float(np.sqrt(np.sum(t_dot**2) + np.sum(x_dot**2)))
        if np.all(np.isfinite(t_new)) and np.all(np.isfinite(x_new)):
            # finite but absurd neighbour values (the wire admits any finite float) can overflow the
            # law; such a step is not taken, so the estimate stays finite and recovers with sane values
            self._t, self._x = t_new, x_new

    @property
    def t(self) -> np.ndarray:
        return self._t

    @property
    def x(self) -> np.ndarray:
        return self._x

    def residual(self) -> float:
        return self._residual


def _pose_measurements(local: LocalGraph) -> bytes:
    """The ``meas`` reply of a robot-trajectory agent: its poses and the measurements whose first
    pose it owns (each counted once in the team)."""
    g = local.graph
    own = g.i < local.k
    ids = np.concatenate([local.poses, local.foreign])
    return encode_pose_measurements(local.agent, g.dimension, local.poses, local.neighbours, ids[g.i[own]],
                                    ids[g.j[own]], g.t[own], g.R[own], g.kappa[own], g.tau[own])


class GaussNewtonEstimator:
    """One robot-trajectory agent running the distributed block Gauss–Newton estimator.

    The maths is :class:`swarmpose.gauss_newton.block.agent.GaussNewtonAgent` (distributed chordal start, then block
    Gauss–Newton on the SE-Sync objective of its incident edges with the neighbours' latest
    separator poses held fixed).  This adapter gives it the transport's shape: its state
    message is the union of the separator poses its neighbour agents need (``PoseState``), its
    ``meas`` reply its poses and the measurements whose first pose it owns (so the observer
    can rebuild the graph and the centralized optimum), and its ``estimate`` queryable all its
    poses.  A separator measurement is known to both agents it joins (as inter-robot loop
    closures are in multi-robot SLAM), so no start-up exchange is needed.
    """

    def __init__(self, local: LocalGraph, options: GNOptions = GNOptions()) -> None:
        self.local = local
        self.gn = GaussNewtonAgent(local, options)
        self.agent = local.agent
        self.neighbours = list(local.neighbours)
        self.handshake = False
        self.lockstep = False
        self._residual = float("nan")
        self._meas = _pose_measurements(local)

    def decode_state(self, payload: bytes, key_id: int) -> PoseState | Rejected:
        return decode_pose_state(payload, key_id, self.local.dimension)

    def state_payload(self, inc: int, k: int, stamp: float) -> bytes:
        msg = self.gn.message(None)
        return encode_pose_state(self.agent, inc, k, stamp, msg.phase, msg.settled, msg.ids, msg.t, msg.R)

    def meas_payload(self) -> bytes:
        return self._meas

    def estimate_payload(self) -> bytes:
        t, R = self.gn.estimate()
        return encode_pose_state(self.agent, 0, self.gn.version, 0.0, self.gn.phase, self.gn.settled,
                                 self.local.poses, t, R)

    def start(self, neighbour_measurements: Mapping[int, MeasurementSet]) -> None:
        """Nothing to exchange: the local graph came with the agent's own data."""

    def resume(self, own_state: PoseState) -> None:
        """A restarted agent continues its version numbers (the agent loop does) but not its poses:
        its state messages carry only separator poses, so it starts again from its initial
        estimate and the block updates pull it back (they never raise the cost)."""

    def step(self, latest: Mapping[int, PoseState], scale: float = 1.0) -> None:
        for msg in latest.values():
            self.gn.receive(GNMessage(msg.id, msg.k, msg.phase, msg.settled, msg.ids, msg.t, msg.R))
        if self.gn.may_step():
            report = self.gn.step(scale)
            self._residual = report.change if report.change is not None else report.report.cost_before - report.report.cost_after

    def residual(self) -> float:
        return self._residual


class TwoLevelEstimator:
    """One robot-trajectory agent running the ``two-level`` method of the ``gauss-newton`` estimator.

    The maths is :class:`swarmpose.gauss_newton.two_level.agent.TwoLevelAgent` (the chordal start and PS, every
    linear system solved by two-level conjugate gradients over bulk-synchronous stages).  Its
    state message is the stage message of :mod:`swarmpose.gauss_newton.two_level.stages` (``wire.encode_stage_state``); ``meas``
    and ``estimate`` are those of the block method, so the observer treats both alike.  A step
    hands every neighbour's newest message to the stage runner and completes what it can; the
    transport's heartbeat re-sends the latest message, which is all a lost one costs.
    """

    def __init__(self, local: LocalGraph, team: list[int], init: str = "chordal") -> None:
        self.local = local
        self.agent = local.agent
        self.neighbours = list(local.neighbours)
        self.handshake = False
        self.lockstep = True
        self.method = TwoLevelAgent(local, team, init)
        self._reported = False
        self._meas = _pose_measurements(local)

    def decode_state(self, payload: bytes, key_id: int) -> StageState | Rejected:
        return decode_stage_state(payload, key_id)

    def state_payload(self, inc: int, k: int, stamp: float) -> bytes:
        msg = self.method.message()
        return encode_stage_state(self.agent, inc, k, stamp, msg.stage, msg.current, msg.previous)

    def meas_payload(self) -> bytes:
        return self._meas

    def estimate_payload(self) -> bytes:
        t, R = self.method.estimate()
        runner = self.method.runner
        return encode_pose_state(self.agent, 0, runner.stage, 0.0, self.method.phase,
                                 runner.done and runner.failure is None, self.local.poses, t, R)

    def start(self, neighbour_measurements: Mapping[int, MeasurementSet]) -> None:
        """Nothing to exchange: the local graph came with the agent's own data."""

    def resume(self, own_state: StageState) -> None:
        """Stages run in lock-step from the start: a restarted agent cannot take up a stage again."""

    def step(self, latest: Mapping[int, StageState], scale: float = 1.0) -> bool:
        """Whether a stage was completed or the gather in progress learnt a contribution."""
        for msg in latest.values():
            self.method.receive(StageMessage(msg.id, msg.stage, msg.current, msg.previous))
        progressed = self.method.advance()
        failure = self.method.runner.failure
        if failure is not None and not self._reported:
            self._reported = True
            print(f"agent {self.agent}: two-level stages stopped ({failure}); keeping the last estimate",
                  file=sys.stderr, flush=True)
        return progressed

    def residual(self) -> float:
        """The team's cost at the last accepted Gauss–Newton step (NaN before)."""
        return float("nan") if self.method.cost is None else self.method.cost


def make_estimator(problem: LocalProblem, estimator: str, mode: str, law: str, consistency: str,
                   step_size: float | None) -> ConsensusEstimator:
    """The consensus estimator named on the command line (``gauss-newton`` is built from a scenario)."""
    if estimator != "consensus":
        raise SwarmposeError(f"estimator {estimator!r} is built by make_gauss_newton; available: {', '.join(ESTIMATORS)}")
    return ConsensusEstimator(problem, mode, law, consistency, step_size)


def make_gauss_newton(scenario: Scenario, agent: int, init: str = "chordal",
                      method: str = "block") -> GaussNewtonEstimator | TwoLevelEstimator:
    """The ``gauss-newton`` estimator of ``agent`` (one of the scenario's owners), by ``method``:
    ``block`` (barrier-free block updates) or ``two-level`` (lock-step PS with two-level CG).
    The team list is all the two-level agents read of the others."""
    if method not in GN_METHODS:
        raise SwarmposeError(f"unknown gauss-newton method {method!r}; available: {', '.join(GN_METHODS)}")
    local = local_graph(scenario, agent)
    if method == "two-level":
        return TwoLevelEstimator(local, sorted(set(owners(scenario).tolist())), init)
    return GaussNewtonEstimator(local, GNOptions(init=init))
