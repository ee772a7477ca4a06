"""The consensus estimator family: the consensus paper's law, its consistency processing, the
Theorem 3 equilibrium set, the agent's estimator, its messages and the observer's judgement.

* :mod:`.consistency` — Definitions 1–3, the pairwise processing (19)/(20), fusion of repeats;
* :mod:`.law` — dynamics (1) with inputs (3)/(21), per agent and stacked;
* :mod:`.equilibrium` — Theorem 3: the equilibrium set and the drift;
* :mod:`.problem` — a scenario processed as its agents would, and a state's distance to Theorem 3;
* :mod:`.estimator` — one agent (:class:`~.estimator.ConsensusEstimator`);
* :mod:`.messages` — its ``state`` and ``meas`` messages;
* :mod:`.judge` — the observer's reference for a consensus team.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from swarmpose.consensus.messages import MeasurementSet, decode_measurements
from swarmpose.consensus.options import ConsensusOptions
from swarmpose.families import EstimatorFamily

if TYPE_CHECKING:
    from swarmpose.families import Judge
    from swarmpose.problem.agent_file import AgentData
    from swarmpose.problem.scenario import Scenario
    from swarmpose.runtime.estimator import Estimator

NAME = "consensus"
# --rate auto (swarmpose.runtime.pacing): as fast as the machine delivers the team's states, up to 100 Hz.
DEFAULT_RATE = "auto"


def make_estimator(data: AgentData, options: ConsensusOptions) -> Estimator:
    """The consensus estimator of one agent (one pose per agent: its id)."""
    from swarmpose.consensus.estimator import ConsensusEstimator
    from swarmpose.consensus.robust import robust_test

    problem = data.local_problem()
    scenario = getattr(data, "scenario", None)  # a whole scenario carries its noise model; an agent file does not
    noise = {} if scenario is None else scenario.noise
    robust = robust_test(options.robust, noise, problem.dimension, options.threshold, options.noise_t, options.noise_r)
    return ConsensusEstimator(problem, options.mode, options.translation_law, options.consistency,
                              options.step_size, robust)


def make_judge(measurements: Mapping[int, Any], scenario: Scenario | None) -> Judge:
    """The Theorem 3 reference of a consensus team."""
    from swarmpose.consensus.judge import ConsensusJudge

    return ConsensusJudge(measurements, scenario)


FAMILY = EstimatorFamily(name=NAME, options=ConsensusOptions, default_rate_hz=lambda options: DEFAULT_RATE,
                         make_estimator=make_estimator, decode_measurements=decode_measurements,
                         measurement_type=MeasurementSet, make_judge=make_judge)
