"""The block method behind the runtime's :class:`~swarmpose.runtime.estimator.Estimator` interface."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from swarmpose.gauss_newton.block.agent import AgentStep, BlockAgent, BlockOptions
from swarmpose.gauss_newton.messages import (
    PoseMeasurementSet,
    PoseState,
    decode_pose_measurements,
    decode_pose_state,
    encode_pose_state,
    pose_measurements,
)
from swarmpose.gauss_newton.phases import GAUSS_NEWTON
from swarmpose.problem.local_graph import LocalGraph
from swarmpose.runtime.estimator import stale_step_scale
from swarmpose.runtime.wire import Rejected

# A block update's scale shrinks once the foreign poses are older than two of the agent's own steps
# (the age a value has under ``--rate auto``'s queueing target, swarmpose.runtime.pacing).
BLOCK_FRESH_STEPS = 2.0


class PoseAgentAdapter:
    """What every block-method agent shows the transport: its ``meas`` reply (its poses and the
    measurements whose first pose it owns, so the observer can rebuild the graph and the centralized
    optimum), the decoders of the pose messages, no start-up exchange (a separator measurement is
    known to both agents it joins, as inter-robot loop closures are in multi-robot SLAM), and the
    size of the last update."""

    lockstep = False

    def __init__(self, local: LocalGraph) -> None:
        self.local = local
        self.agent = local.agent
        self.neighbours = list(local.neighbours)
        self.handshake = False
        self.on_accept: Callable[[int, Any], None] | None = None
        self._residual = float("nan")
        self._meas = pose_measurements(local)

    def decode_state(self, payload: bytes, key_id: int) -> PoseState | Rejected:
        return decode_pose_state(payload, key_id, self.local.dimension)

    def decode_measurements(self, payload: bytes, key_id: int) -> PoseMeasurementSet | Rejected:
        return decode_pose_measurements(payload, key_id)

    def meas_payload(self) -> bytes:
        return self._meas

    def start(self, neighbour_measurements: Mapping[int, Any]) -> None:
        """Nothing to exchange: the local graph came with the agent's own data."""

    def residual(self) -> float:
        return self._residual

    def _record(self, done: AgentStep) -> None:
        """Keep the size of an update: the block change (chordal sweeps) or the cost decrease."""
        if done.change is not None:
            self._residual = done.change
        elif done.report is not None:
            self._residual = done.report.cost_before - done.report.cost_after


class BlockEstimator(PoseAgentAdapter):
    """One robot-trajectory agent running the distributed block Gauss–Newton estimator.

    The maths is :class:`~swarmpose.gauss_newton.block.agent.BlockAgent` (distributed chordal start,
    then block Gauss–Newton on the SE-Sync objective of its incident edges with the neighbours'
    latest separator poses held fixed).  Its state message is the union of the separator poses its
    neighbour agents need, its ``estimate`` queryable serves all its poses.  On the wire a state's
    version is the sender's loop iteration, which a restarted agent continues, so its neighbours
    keep taking its messages.
    """

    def __init__(self, local: LocalGraph, options: BlockOptions = BlockOptions()) -> None:
        super().__init__(local)
        self.gn = BlockAgent(local, options)

    def state_payload(self, inc: int, k: int, stamp: float) -> bytes:
        msg = self.gn.message(None)
        return encode_pose_state(self.agent, inc, k, stamp, msg.phase, msg.settled, msg.ids, msg.t, msg.R)

    def estimate_payload(self) -> bytes:
        t, R = self.gn.estimate()
        return encode_pose_state(self.agent, 0, self.gn.version, 0.0, self.gn.phase, self.gn.settled,
                                 self.local.poses, t, R)

    def resume(self, own_state: PoseState) -> None:
        """A restarted agent continues its version numbers (the agent loop does); its poses only
        from a message that has all of them in the Gauss–Newton phase — its own ``estimate`` reply
        kept in its ``--state-dir`` file (:meth:`BlockAgent.restore`).  Its neighbours hold only
        its separator poses: from those, and from a state saved during the chordal start, it starts
        again from its initial estimate and the block updates pull it back (they never raise the cost)."""
        if own_state.phase == GAUSS_NEWTON and np.array_equal(np.sort(own_state.ids), self.local.poses):
            self.gn.restore(own_state)

    def step(self, latest: Mapping[int, PoseState], staleness: float = 0.0) -> None:
        """The block update with the latest foreign poses, shrunk once they are more than
        :data:`BLOCK_FRESH_STEPS` of this agent's steps old."""
        for msg in latest.values():
            self.gn.receive(msg)
        if self.gn.may_step():
            self._record(self.gn.step(stale_step_scale(staleness, BLOCK_FRESH_STEPS)))
