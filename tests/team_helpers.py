"""Real teams without processes: the observer's judge of a scenario's team, built from the very
``meas`` payloads its agents serve, the team's estimates as the in-process simulator ends them
(used by the bag, g2o and plot tests), and a team of started consensus agents to step by hand."""

from __future__ import annotations

from typing import Any

import numpy as np

from swarmpose import families
from swarmpose.consensus.estimator import ConsensusEstimator
from swarmpose.consensus.messages import State, decode_measurements
from swarmpose.families import Judge
from swarmpose.gauss_newton.messages import PoseState
from swarmpose.gauss_newton.phases import GAUSS_NEWTON
from swarmpose.geometry import rotation
from swarmpose.problem.agent_file import ScenarioAgent
from swarmpose.problem.local import local_problem
from swarmpose.problem.scenario import Scenario
from swarmpose.tools.simulation import SimulateOptions, simulate
from tests.runtime_helpers import accepted


def observed_judge(scenario: Scenario, estimator: str = "consensus") -> Judge:
    """The judge an observer builds for ``scenario``'s team of ``estimator`` agents (their ``meas`` replies)."""
    family = families.family(estimator)
    options = family.options()
    meas = {}
    for a in scenario.agents():
        payload = family.make_estimator(ScenarioAgent(scenario, a), options).meas_payload()
        meas[a] = accepted(family.decode_measurements(payload, a))
    return families.make_judge(meas, scenario)


def simulated_team(scenario: Scenario, estimator: str = "consensus") -> tuple[Judge, dict[int, Any], dict[str, Any]]:
    """(judge, every agent's final estimate as the observer decodes it, the simulation report)."""
    judge = observed_judge(scenario, estimator)
    report = simulate(scenario, SimulateOptions(estimator=estimator)).report
    t = np.array([e["t"] for e in report["estimates"]])
    x = np.array([e["x"] for e in report["estimates"]])
    estimates: dict[int, Any]
    if estimator == "consensus":
        estimates = {a: State(id=a, inc=1, k=1, t=t[a], x=x[a], stamp=0.0) for a in judge.agents}
    else:
        owner = np.arange(scenario.n) if scenario.owner is None else np.asarray(scenario.owner)
        R = rotation.exp(x)
        estimates = {a: PoseState(id=a, k=1, phase=GAUSS_NEWTON, settled=True, ids=np.flatnonzero(owner == a),
                                  t=t[owner == a], R=R[owner == a]) for a in judge.agents}
    return judge, estimates, report


def started_consensus_team(scenario: Scenario) -> list[ConsensusEstimator]:
    """One consensus agent per agent of ``scenario``, started with its neighbours' ``meas`` payloads as
    an agent process starts (the start-up round without the network)."""
    agents = [ConsensusEstimator(local_problem(scenario, a)) for a in scenario.agents()]
    meas = {a.agent: accepted(decode_measurements(a.meas_payload(), a.agent)) for a in agents}
    for a in agents:
        a.start({j: meas[j] for j in a.neighbours})
    return agents
