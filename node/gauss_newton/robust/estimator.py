"""The robust block method (``--robust gnc-tls``) behind the runtime's
:class:`~swarmpose.runtime.estimator.Estimator` interface.

The maths is :class:`~swarmpose.gauss_newton.robust.agent.RobustBlockAgent`; what differs from the
plain :class:`~swarmpose.gauss_newton.block.estimator.BlockEstimator` is the schedule.  The agent steps
in Gauss–Seidel rounds (the agent module's "Rounds"), so its state carries its *round* as the version
``k`` (not the runtime's loop iteration), a step is taken only when the round rule allows it — a loop
iteration without one publishes nothing new — and the runtime's delay damping is not applied: every
round uses the values that round is defined by, which is what makes the run over processes the
simulator's ``gauss-seidel`` run exactly, whatever the timing.  Rounds wait for messages, so the
estimator is lock-step (the transport blocks rather than drop under load).  Its ``estimate`` reply
adds the weights this agent decides, which the observer's judge reports
(:mod:`swarmpose.gauss_newton.judge`).

A restarted agent starts at round 0 and its neighbours, who hold a later round of it, ignore it: a
robust team does not take a member back (docs/distributed.md, "Robust (GNC) across the team").
"""

from __future__ import annotations

from collections.abc import Mapping

from swarmpose.gauss_newton.block.agent import SOR_RELAXATION, BlockOptions
from swarmpose.gauss_newton.block.estimator import PoseAgentAdapter
from swarmpose.gauss_newton.messages import PoseState, encode_pose_state
from swarmpose.gauss_newton.robust.agent import RobustBlockAgent, TeamRobust
from swarmpose.problem.local_graph import LocalGraph


def robust_block_options(init: str) -> BlockOptions:
    """The block options of a robust agent: the simulator's ``gauss-seidel`` ones (ω = 1.8, block
    successive over-relaxation, safe because every round sees current values)."""
    return BlockOptions(init=init, relaxation=SOR_RELAXATION)


class RobustBlockEstimator(PoseAgentAdapter):
    """One agent of a robust team over the transport (module docstring)."""

    lockstep = True

    def __init__(self, local: LocalGraph, options: BlockOptions, robust: TeamRobust) -> None:
        super().__init__(local)
        self.gn = RobustBlockAgent(local, options, robust)

    def state_payload(self, inc: int, k: int, stamp: float) -> bytes:
        """The state of the agent's current round (its version; the loop iteration ``k`` is not used)."""
        msg = self.gn.message(None)
        return encode_pose_state(self.agent, inc, msg.k, stamp, msg.phase, msg.settled, msg.ids, msg.t, msg.R,
                                 msg.robust)

    def estimate_payload(self) -> bytes:
        t, R = self.gn.estimate()
        return encode_pose_state(self.agent, 0, self.gn.version, 0.0, self.gn.phase, self.gn.settled,
                                 self.local.poses, t, R, self.gn.decided())

    def resume(self, own_state: PoseState) -> None:
        """Nothing to take up: the team's rounds went on without this agent (module docstring)."""

    def step(self, latest: Mapping[int, PoseState], staleness: float = 0.0) -> bool:
        """The next round if the round rule allows it (``staleness`` is not used: module docstring);
        whether there is a new state to publish."""
        for msg in latest.values():
            self.gn.receive(msg)
        if not self.gn.may_step():
            return False
        self._record(self.gn.step())
        return True
