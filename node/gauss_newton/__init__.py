"""The gauss-newton estimator family: distributed maximum likelihood for robot-trajectory agents.

Two methods, each with its maths, its agent-side estimator and its messages:

* :mod:`.block` — barrier-free block updates: the distributed chordal start, then block
  Gauss–Newton steps of each agent's poses with its neighbours' latest separator poses held;
* :mod:`.two_level` — the centralized pipeline (chordal, positions, PS) run by the agents in
  lock-step, every linear system solved by two-level preconditioned conjugate gradients.

Shared: :mod:`.messages` (pose states, pose-graph ``meas`` replies), :mod:`.phases`, and
:mod:`.judge` (the observer's centralized reference).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from swarmpose.errors import SwarmposeError
from swarmpose.families import EstimatorFamily
from swarmpose.gauss_newton.messages import NAME, PoseMeasurementSet, decode_pose_measurements
from swarmpose.gauss_newton.options import METHODS, GaussNewtonOptions, robust_options

if TYPE_CHECKING:
    from swarmpose.families import Judge
    from swarmpose.problem.agent_file import AgentData
    from swarmpose.problem.scenario import Scenario
    from swarmpose.runtime.estimator import Estimator

BLOCK_RATE_HZ = 100.0


def default_rate_hz(options: GaussNewtonOptions) -> float:
    """100 Hz for block updates; 0 (as fast as messages come) for the lock-step two-level stages and
    the robust block method's Gauss–Seidel rounds."""
    return 0.0 if options.gn_method == "two-level" or options.robust != "none" else BLOCK_RATE_HZ


def make_estimator(data: AgentData, options: GaussNewtonOptions) -> Estimator:
    """The ``gauss-newton`` estimator of one agent, by method: ``block`` (barrier-free block updates)
    or ``two-level`` (lock-step PS with two-level CG; the team list is all it reads of the others)."""
    if options.gn_method not in METHODS:
        raise SwarmposeError(f"unknown gauss-newton method {options.gn_method!r}; available: {', '.join(METHODS)}")
    # its flags are checked before the data is read
    robust = robust_options(options.robust, options.threshold, options.trust_odometry, options.gn_method)
    if options.gn_method == "two-level":
        from swarmpose.gauss_newton.two_level.estimator import TwoLevelEstimator

        return TwoLevelEstimator(data.local_graph(), data.team(), options.gn_init)
    if robust is not None:
        from swarmpose.gauss_newton.robust.agent import TeamRobust
        from swarmpose.gauss_newton.robust.estimator import RobustBlockEstimator, robust_block_options

        return RobustBlockEstimator(data.local_graph(), robust_block_options(options.gn_init),
                                    TeamRobust(robust, len(data.team())))
    from swarmpose.gauss_newton.block.agent import BlockOptions
    from swarmpose.gauss_newton.block.estimator import BlockEstimator

    return BlockEstimator(data.local_graph(), BlockOptions(init=options.gn_init))


def make_judge(measurements: Mapping[int, Any], scenario: Scenario | None) -> Judge:
    """The centralized RS+PS reference of a gauss-newton team."""
    from swarmpose.gauss_newton.judge import GaussNewtonJudge

    return GaussNewtonJudge(measurements, scenario)


FAMILY = EstimatorFamily(name=NAME, options=GaussNewtonOptions, default_rate_hz=default_rate_hz,
                         make_estimator=make_estimator, decode_measurements=decode_pose_measurements,
                         measurement_type=PoseMeasurementSet, make_judge=make_judge)
