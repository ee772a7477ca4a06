"""Per-agent files run the gauss-newton estimator too: the "trajectory" section gives each agent
exactly the local graph it builds from the whole scenario, and a team runs from the files alone."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmpose.errors import SwarmposeError
from swarmpose.problem.agent_file import ScenarioAgent, agent_document, agent_file_from_dict, load_agent_file
from swarmpose.problem.local_graph import LocalGraph
from swarmpose.problem.scenario import Scenario, save_scenario
from swarmpose.tools.launch.processes import ProcessGroup, free_port
from swarmpose.tools.observe.observer import ObserveOptions
from swarmpose.tools.observe.watch import observe
from swarmpose.tools.scenarios import generators
from swarmpose.tools.scenarios.split import split_scenario
from tests.runtime_helpers import unique_namespace, wait_until_gone


def _trajectories(agents: int, seed: int, dimension: int = 3) -> Scenario:
    """A 6 × 4 grid split into ``agents`` contiguous robot trajectories."""
    scenario = generators.grid(6, 4, seed=seed, noise_t=0.05, noise_r_deg=2.0, dimension=dimension)
    scenario.owner = (np.arange(scenario.n) * agents // scenario.n).astype(np.int64)
    return scenario


def _assert_same(a: LocalGraph, b: LocalGraph) -> None:
    assert a.agent == b.agent
    for name in ("poses", "foreign", "anchored", "initial_t", "initial_R"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for name in ("i", "j", "t", "R", "kappa", "tau"):
        assert np.array_equal(getattr(a.graph, name), getattr(b.graph, name)), name
    assert a.graph.n == b.graph.n and a.graph.dimension == b.graph.dimension
    for table in ("receives", "sends"):
        x, y = getattr(a, table), getattr(b, table)
        assert x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x), table


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 6), st.integers(0, 10_000), st.sampled_from([2, 3]))
def test_a_split_file_gives_back_the_agents_local_graph_bit_for_bit(agents: int, seed: int, dimension: int) -> None:
    scenario = _trajectories(agents, seed, dimension)
    for a in scenario.agents():
        doc = json.loads(json.dumps(agent_document(scenario, a)))  # through JSON text, as on disk
        from_file = agent_file_from_dict(doc, "agent.json")
        _assert_same(from_file.local_graph(), ScenarioAgent(scenario, a).local_graph())
        assert from_file.team() == scenario.agents()


def test_multi_pose_agents_get_no_consensus_section(tmp_path: Path) -> None:
    scenario = _trajectories(3, seed=2)
    save_scenario(scenario, tmp_path / "grid.json")
    files = split_scenario(scenario, tmp_path / "agents")
    doc = json.loads(files[0].read_text())
    assert "neighbours" not in doc and "trajectory" in doc
    agent_file = load_agent_file(files[0])
    assert agent_file.consensus is None
    with pytest.raises(SwarmposeError, match="has no consensus section .* --estimator gauss-newton"):
        agent_file.local_problem()


def test_one_pose_agents_get_both_sections(tmp_path: Path) -> None:
    files = split_scenario(generators.paper_ring(5, seed=1), tmp_path / "agents")
    agent_file = load_agent_file(files[2])
    assert agent_file.consensus is not None and agent_file.consensus.agent == 2
    assert agent_file.trajectory is not None and agent_file.trajectory.poses.tolist() == [2]
    assert sorted(agent_file.trajectory.foreign.tolist()) == [1, 3]


@pytest.mark.parametrize("change, message", [
    (lambda t: t.update(poses=[]), "agent.json: trajectory.poses: expected distinct pose ids in increasing order"),
    (lambda t: t.update(team=[0, 2]), "agent.json: trajectory.team: must hold this agent and every owner"),
    (lambda t: t["measurements"][0].update(tau=-1), "agent.json: trajectory.measurements[0].tau: must be positive"),
    (lambda t: t["measurements"][0].update(to=999), "agent.json: trajectory.measurements[0]: measures 2->999"),
    (lambda t: t["initial"].pop(), "agent.json: trajectory.initial: has 7 entries, expected 8"),
])
def test_bad_trajectory_sections_name_the_file_and_field(change: Callable[[dict[str, Any]], object],
                                                         message: str) -> None:
    doc = agent_document(_trajectories(3, seed=2), 1)
    change(doc["trajectory"])
    with pytest.raises(SwarmposeError, match=re.escape(message)):
        agent_file_from_dict(doc, "agent.json")


@pytest.mark.processes
def test_a_gauss_newton_team_runs_from_per_agent_files_alone(tmp_path: Path) -> None:
    """Four robot-trajectory agents, each given only its own file, reach the centralized optimum."""
    scenario = _trajectories(4, seed=2)
    files = split_scenario(scenario, tmp_path / "agents")
    ns = unique_namespace()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with ProcessGroup(str(tmp_path / "logs")) as group:
        router = group.start("router", ["router", "--listen", endpoint])
        group.wait_for_line(router, "listening on", 15)
        for path in files:
            group.start(path.stem, ["agent", "--config", str(path), "--connect", endpoint, "--namespace", ns,
                                    "--estimator", "gauss-newton"])
        result = observe(ObserveOptions(namespace=ns, connect=(endpoint,), timeout_s=90, expected_agents=4),
                         abort=lambda: ", ".join(c.tail(2) for c in group.crashed()) or None)
    assert result.exit_code == 0, result.report.get("aborted")
    assert result.report["estimator"] == "gauss-newton" and -1e-9 < result.report["relative_gap"] < 1e-6
    assert wait_until_gone(ns, 8.0) == []
