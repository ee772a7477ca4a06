"""The observer's references must report on any team, including one whose estimates diverged."""

from __future__ import annotations

import numpy as np

from swarmpose.consensus import messages
from swarmpose.consensus.estimator import ConsensusEstimator
from swarmpose.consensus.judge import ConsensusJudge
from swarmpose.problem.local import local_problem
from swarmpose.tools.evaluation.truth import team_error_to_truth
from swarmpose.tools.scenarios.generators import paper_ring
from tests.runtime_helpers import accepted


def test_error_to_truth_of_a_diverged_team_is_none_not_a_crash():
    """Estimates of ~1e300 (finite: the wire admits them; a diverged rotation law produced such
    values in a real run) overflow the frame alignment; the reference says None instead of
    raising, and still gives the errors of sane estimates."""
    scenario = paper_ring(5, seed=1)
    agents = {a: ConsensusEstimator(local_problem(scenario, a)) for a in range(5)}
    meas = {a: accepted(messages.decode_measurements(e.meas_payload(), a)) for a, e in agents.items()}
    reference = ConsensusJudge(meas, scenario)
    diverged = {a: messages.State(id=a, inc=1, k=1, t=np.full(3, 1e300), x=np.full(3, 1e300), stamp=0.0)
                for a in agents}
    assert team_error_to_truth(reference, diverged) is None
    assert scenario.truth_t is not None
    sane = {a: messages.State(id=a, inc=1, k=1, t=scenario.truth_t[a], x=np.zeros(3), stamp=0.0) for a in agents}
    errors = team_error_to_truth(reference, sane)
    assert errors is not None and np.isfinite(errors["translation_m"]["rms"])
