"""The two-level method behind the runtime's :class:`~swarmpose.runtime.estimator.Estimator` interface."""

from __future__ import annotations

import sys
from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

from swarmpose.gauss_newton.messages import (
    PoseMeasurementSet,
    decode_pose_measurements,
    encode_pose_state,
    pose_measurements,
)
from swarmpose.gauss_newton.two_level.agent import TwoLevelAgent
from swarmpose.gauss_newton.two_level.messages import decode_stage_state, encode_stage_state
from swarmpose.gauss_newton.two_level.stages import StageMessage
from swarmpose.problem.local_graph import LocalGraph
from swarmpose.runtime.wire import Rejected

# Messages sent once a neighbour has been heard reach it: its subscriber was declared before its
# first publication, and the lock-step publisher is reliable and blocks rather than drops.  So a
# state carries in full what some neighbour may lack (not only what is new) until one has gone out
# after every neighbour was heard, and then at every FULL_HEARTBEATS-th heartbeat in a row only
# (a router restart); other heartbeats carry only news.
FULL_HEARTBEATS = 5


class TwoLevelEstimator:
    """One robot-trajectory agent running the ``two-level`` method of the ``gauss-newton`` estimator.

    The maths is :class:`~swarmpose.gauss_newton.two_level.agent.TwoLevelAgent` (the chordal start
    and PS, every linear system solved by two-level conjugate gradients over bulk-synchronous
    stages).  Its state message is the stage message (:mod:`.messages`); ``meas`` and ``estimate``
    are those of the block method, so the observer treats both alike.  A step hands every
    message the runtime's table accepted (:meth:`absorb`) to the stage runner and completes what it
    can; a message carries only what is new, the first after every neighbour was heard and a
    heartbeat now and then (``FULL_HEARTBEATS``) what some neighbour may still lack.
    """

    def __init__(self, local: LocalGraph, team: list[int], init: str = "chordal") -> None:
        self.local = local
        self.agent = local.agent
        self.neighbours = list(local.neighbours)
        self.handshake = False
        self.lockstep = True
        self.on_accept: Callable[[int, Any], None] | None = self.absorb
        self.method = TwoLevelAgent(local, team, init)
        self._reported = False
        self._meas = pose_measurements(local)
        self._arrived: deque[StageMessage] = deque()
        self._absorbing = False
        self._progressed = False  # the last step completed something: the next message is a delta
        self._stepped = False  # the runtime steps once every neighbour has been heard
        self._owe_full = True
        self._quiet = 0  # heartbeats since the last progress

    def decode_state(self, payload: bytes, key_id: int) -> StageMessage | Rejected:
        return decode_stage_state(payload, key_id)

    def decode_measurements(self, payload: bytes, key_id: int) -> PoseMeasurementSet | Rejected:
        return decode_pose_measurements(payload, key_id)

    def absorb(self, key_id: int, msg: StageMessage) -> None:
        """Every state the runtime's table accepts, in arrival order (on Zenoh's thread): a message
        the table replaces before the next step still reaches the stage runner."""
        self._absorbing = True
        self._arrived.append(msg)

    def state_payload(self, inc: int, k: int, stamp: float) -> bytes:
        heartbeat, self._progressed = not self._progressed, False
        self._quiet = self._quiet + 1 if heartbeat else 0
        full = self._owe_full or (heartbeat and self._quiet % FULL_HEARTBEATS == 0)
        self._owe_full = self._owe_full and not (full and self._stepped)
        msg = self.method.message(full)
        return encode_stage_state(self.agent, inc, k, stamp, msg.stage, msg.current, msg.previous)

    def meas_payload(self) -> bytes:
        return self._meas

    def estimate_payload(self) -> bytes:
        t, R = self.method.estimate()
        runner = self.method.runner
        return encode_pose_state(self.agent, 0, runner.stage, 0.0, self.method.phase,
                                 runner.done and runner.failure is None, self.local.poses, t, R)

    def start(self, neighbour_measurements: Mapping[int, Any]) -> None:
        """Nothing to exchange: the local graph came with the agent's own data."""

    def resume(self, own_state: StageMessage) -> None:
        """Stages run in lock-step from the start: a restarted agent cannot take up a stage again."""

    def step(self, latest: Mapping[int, StageMessage], staleness: float = 0.0) -> bool:
        """Whether a stage was completed or the gather in progress learnt a contribution."""
        self._stepped = True
        if self._absorbing:
            while self._arrived:
                self.method.receive(self._arrived.popleft())
        else:  # a transport without absorb: the newest messages are all there is
            for msg in latest.values():
                self.method.receive(msg)
        progressed = self.method.advance()
        self._progressed = self._progressed or progressed
        failure = self.method.runner.failure
        if failure is not None and not self._reported:
            self._reported = True
            print(f"agent {self.agent}: two-level stages stopped ({failure}); keeping the last estimate",
                  file=sys.stderr, flush=True)
        return progressed

    def residual(self) -> float:
        """The team's cost at the last accepted Gauss–Newton step (NaN before)."""
        return float("nan") if self.method.cost is None else self.method.cost
