"""One agent running the consensus law (:mod:`.law`) behind the runtime's
:class:`~swarmpose.runtime.estimator.Estimator` interface.

At start-up the agent processes its raw measurements against its neighbours' (pairwise
consistency (19)/(20)); then every iteration takes one Euler step of (1) with inputs (3b) and
(21) (or (3a)) from the latest state received from each neighbour.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from swarmpose.consensus import law
from swarmpose.consensus.agent_law import AgentLaw
from swarmpose.consensus.law import Bundle, LocalMeasurements, build_local
from swarmpose.consensus.messages import (
    MeasurementSet,
    State,
    decode_measurements,
    decode_state,
    encode_measurements,
    encode_state,
)
from swarmpose.consensus.options import CONSISTENCY_OPTIONS, MODES, TRANSLATION_LAWS
from swarmpose.consensus.robust import PairwiseTest
from swarmpose.errors import SwarmposeError
from swarmpose.geometry import rotation
from swarmpose.problem.local import LocalProblem
from swarmpose.runtime.estimator import stale_step_scale
from swarmpose.runtime.wire import Rejected

# The rotation law's step is shrunk once a neighbour value is older than one of the agent's own step
# intervals, the age of the values a synchronous (Jacobi) iteration uses.  Its interaction matrix
# (2) turns the update by up to θ/2 and scales it by up to (θ/2)/sin(θ/2), so with large rotations
# the delayed law oscillates where the linear one would not (docs/runtime.md, "Loss and delay").
# The translation laws (3a)/(21) are not shrunk: with a self-weight 1 − ε·d_i ≥ ½ a step is a
# convex combination of the agent's value and its neighbours' (older) ones, which converges for
# any bounded delay.
ROTATION_FRESH_STEPS = 1.0
# A step that moves no coordinate by more than this, relative to max(1, |coordinate|), is rounding: a few
# units in the last place of a float64 at the scale of the estimate.
ROUNDING_MOVE = 8 * sys.float_info.epsilon


def _moved(before: list[float], after: list[float]) -> bool:
    return any(abs(b - a) > ROUNDING_MOVE * max(1.0, abs(a)) for a, b in zip(before, after, strict=True))


class ConsensusEstimator:
    """One agent running the consensus law.

    Step size: ``ε_i = 1/(2·max(d_i, max_j d_j))`` over the agent and its neighbours (their
    degrees come with their measurements at start-up) unless given.  This is
    :func:`swarmpose.consensus.law.step_size` with the largest degree the agent can see: every
    agent's self-weight ``1 − ε_i d_i`` stays ≥ ½, the condition for asynchronous
    convergence with stale values; the equilibrium set does not depend on ε.
    """

    def __init__(self, problem: LocalProblem, mode: str = "pose", law: str = "21", consistency: str = "pairwise",
                 step_size: float | None = None, robust: PairwiseTest | None = None) -> None:
        if mode not in MODES or law not in TRANSLATION_LAWS or consistency not in CONSISTENCY_OPTIONS:
            raise SwarmposeError(f"unknown mode/law/consistency {mode}/{law}/{consistency}")
        if mode == "translation" and problem.known_R is None:
            raise SwarmposeError("translation mode holds rotations at their true values; the scenario has no truth")
        if step_size is not None and not step_size > 0:
            raise SwarmposeError(f"--step-size must be positive, got {step_size}")
        self.problem = problem
        self.mode, self.law, self.consistency = mode, law, consistency
        self.eps = step_size
        self.robust = robust
        self._t = problem.initial_t.astype(np.float64).copy()
        if mode == "translation":
            assert problem.known_R is not None  # refused above
            self._x = rotation.log(problem.known_R)
        else:
            self._x = problem.initial_x.astype(np.float64).copy()
        self.local: LocalMeasurements | None = None
        self._law: AgentLaw | None = None
        self._order: list[int] = []
        self._residual = float("nan")
        self.agent = problem.agent
        self.neighbours = problem.neighbours.tolist()
        self.handshake = True
        self.lockstep = False
        self.on_accept: Callable[[int, Any], None] | None = None

    def decode_state(self, payload: bytes, key_id: int) -> State | Rejected:
        return decode_state(payload, key_id, self.problem.dimension)

    def decode_measurements(self, payload: bytes, key_id: int) -> MeasurementSet | Rejected:
        return decode_measurements(payload, key_id)

    def state_payload(self, inc: int, k: int, stamp: float) -> bytes:
        return encode_state(self.agent, inc, k, self._t, self._x, stamp)

    def meas_payload(self) -> bytes:
        p = self.problem
        return encode_measurements(p.agent, p.dimension, p.to, p.t, p.R, **self.settings())

    def estimate_payload(self) -> None:
        return None

    def settings(self) -> dict[str, Any]:
        """What the agent announces with its measurements (so peers and observer agree); the pairwise
        test only when one is used, so a non-robust agent's message is as before."""
        out: dict[str, Any] = {"estimator": "consensus", "mode": self.mode, "law": self.law,
                               "consistency": self.consistency,
                               "known_R": self.problem.known_R if self.mode == "translation" else None}
        if self.robust is not None:
            out["robust"] = self.robust
        return out

    def start(self, neighbour_measurements: Mapping[int, MeasurementSet]) -> None:
        p = self.problem
        known = None
        if self.mode == "translation":
            missing = [j for j, m in neighbour_measurements.items() if m.known_R is None]
            if missing:
                raise SwarmposeError(f"agent {p.agent}: neighbours {missing} did not send their known rotation")
            assert p.known_R is not None  # __init__ refuses translation mode without it
            # no neighbour is missing its rotation (checked above), so the filter drops nothing
            known = {p.agent: p.known_R,
                     **{j: m.known_R for j, m in neighbour_measurements.items() if m.known_R is not None}}
        self._check_robust(neighbour_measurements)
        self.local = build_local(p.agent, Bundle(to=p.to, t=p.t, R=p.R), neighbour_measurements, self.consistency,
                                 known, self.robust)
        if self.eps is None:
            degrees = [self.local.degree] + [len(np.unique(m.to)) for m in neighbour_measurements.values()]
            self.eps = law.step_size(max(degrees))
        self._law = AgentLaw(self.local, self.mode, self.law)
        self._order = self.local.neighbours.tolist()

    def _check_robust(self, neighbour_measurements: Mapping[int, MeasurementSet]) -> None:
        """Both agents of an edge must run the same test, or they could drop it one-sidedly."""
        differing = sorted(j for j, m in neighbour_measurements.items() if m.robust != self.robust)
        if differing:
            raise SwarmposeError(f"agent {self.agent}: neighbours {differing} announce another --robust test "
                                 f"({neighbour_measurements[differing[0]].robust} vs {self.robust})")

    @property
    def rejected(self) -> tuple[int, ...]:
        """The neighbours whose edge the pairwise test dropped at start-up."""
        return () if self.local is None else self.local.rejected

    def resume(self, own_state: State) -> None:
        """Continue from a published estimate; in ``translation`` mode the rotation stays the known one."""
        self._t = own_state.t.copy()
        if self.mode != "translation":
            self._x = own_state.x.copy()

    def step(self, latest: Mapping[int, State], staleness: float = 0.0) -> bool:
        """One Euler step of (1) (:class:`~.agent_law.AgentLaw`, the law in plain floats), the rotation
        part shrunk for old neighbour values (:data:`ROTATION_FRESH_STEPS`).

        Whether the estimate moved by more than rounding (:data:`ROUNDING_MOVE`): a converged team's
        steps move nothing, or a last bit or two as the rounding of each agent's sums goes, and then the
        agent has nothing new to send (the heartbeat carries such moves)."""
        assert self._law is not None and self.eps is not None, "start() must run before step()"
        states = [latest[j] for j in self._order]
        t_i, x_i = self._t.tolist(), self._x.tolist()
        t_dot, x_dot = self._law.velocities(t_i, x_i, [s.t.tolist() for s in states], [s.x.tolist() for s in states])
        h_x = stale_step_scale(staleness, ROTATION_FRESH_STEPS) * self.eps
        t_new = [t + self.eps * v for t, v in zip(t_i, t_dot, strict=True)]
        x_new = [x + h_x * v for x, v in zip(x_i, x_dot, strict=True)]
        self._residual = math.sqrt(sum(v * v for v in t_dot) + sum(v * v for v in x_dot))
        if not (all(math.isfinite(v) for v in t_new) and all(math.isfinite(v) for v in x_new)):
            # finite but absurd neighbour values (the wire admits any finite float) can overflow the
            # law; such a step is not taken, so the estimate stays finite and recovers with sane values
            return False
        self._t, self._x = np.array(t_new), np.array(x_new)
        return _moved(t_i, t_new) or _moved(x_i, x_new)

    @property
    def t(self) -> np.ndarray:
        return self._t

    @property
    def x(self) -> np.ndarray:
        return self._x

    def residual(self) -> float:
        return self._residual

