"""Per-agent files: ``scenario split`` writes exactly what each agent knows; ``agent --config`` runs from it."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from swarmpose.errors import SwarmposeError
from swarmpose.problem.agent_file import FORMAT, classify_configs, load_agent_file
from swarmpose.problem.local import LocalProblem, local_problem
from swarmpose.problem.scenario import load_scenario, save_scenario
from swarmpose.tools.launch.processes import ProcessGroup, free_port
from swarmpose.tools.observe.observer import ObserveOptions
from swarmpose.tools.observe.watch import observe
from swarmpose.tools.scenarios import generators
from tests.runtime_helpers import unique_namespace, wait_until_gone

FIELDS = ("agent", "dimension", "neighbours", "to", "t", "R", "initial_t", "initial_x", "known_R", "name")


def _same(a: LocalProblem | None, b: LocalProblem) -> bool:
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if x is None or y is None or x.shape != y.shape or not np.array_equal(x, y):
                return False
        elif x != y:
            return False
    return True


@pytest.mark.parametrize("dimension", [3, 2])
def test_split_files_give_back_each_agents_local_problem_bit_for_bit(run_cli, tmp_path, dimension):
    scenario = generators.random_geometric(8, seed=2, dimension=dimension)
    save_scenario(scenario, tmp_path / "rg.json")
    code, out, err = run_cli("scenario", "split", tmp_path / "rg.json", "--out-dir", tmp_path / "agents")
    assert code == 0, err
    assert "wrote 8 agent files" in out
    files = sorted((tmp_path / "agents").iterdir())
    assert [f.name for f in files] == sorted(f"agent-{a}.json" for a in range(8))
    for a in range(8):
        path = tmp_path / "agents" / f"agent-{a}.json"
        assert _same(load_agent_file(path).consensus, local_problem(scenario, a))
        doc = json.loads(path.read_text())
        assert doc["format"] == FORMAT and doc["id"] == a
        # Only its own measurements; nothing about any other agent's pose.
        assert len(doc["measurements"]) == int(np.sum(scenario.measurements.i == a))
        assert "truth" not in doc and "poses" not in doc and "edges" not in doc


def test_known_rotation_only_when_the_scenario_has_truth(tmp_path):
    scenario = generators.paper_ring(5, seed=1)
    save_scenario(scenario, tmp_path / "ring.json")
    doc = scenario.to_dict()
    doc["truth"] = None
    (tmp_path / "no-truth.json").write_text(json.dumps(doc))
    from swarmpose.tools.scenarios.split import split_scenario

    split_scenario(load_scenario(tmp_path / "ring.json"), tmp_path / "with")
    split_scenario(load_scenario(tmp_path / "no-truth.json"), tmp_path / "without")
    with_truth = load_agent_file(tmp_path / "with" / "agent-2.json").consensus
    without_truth = load_agent_file(tmp_path / "without" / "agent-2.json").consensus
    assert with_truth is not None and without_truth is not None and scenario.truth_R is not None
    assert with_truth.known_R is not None and np.array_equal(with_truth.known_R, scenario.truth_R[2])
    assert without_truth.known_R is None


def _agent_file(tmp_path, **changes):
    scenario = generators.paper_ring(5, seed=1)
    from swarmpose.problem.agent_file import agent_document

    doc = agent_document(scenario, 0)
    doc.update(changes)
    path = tmp_path / "agent.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize("changes, message", [
    ({"id": "zero"}, "agent.json: id: expected an integer"),
    ({"neighbours": [1, 1]}, "agent.json: neighbours: must be distinct"),
    ({"measurements": []}, "agent.json: measurements: no measurement of neighbours [1, 4]"),
    ({"initial": {"t": [0, 0], "x": [0, 0, 0]}}, "agent.json: initial.t: has shape (2,), expected (3,)"),
    ({"known_R": [[2, 0, 0], [0, 1, 0], [0, 0, 1]]}, "agent.json: known_R:"),
])
def test_bad_agent_files_name_the_file_and_field(tmp_path, changes, message):
    with pytest.raises(SwarmposeError, match=re.escape(message)):
        load_agent_file(_agent_file(tmp_path, **changes))


def test_config_files_are_classified_by_content(tmp_path):
    agent = _agent_file(tmp_path)
    zenoh_conf = tmp_path / "client.json5"
    zenoh_conf.write_text('// a comment: JSON5, not JSON\n{ mode: "client" }\n')
    problem, zenoh_file = classify_configs([str(zenoh_conf), str(agent)])
    assert problem is not None and problem.agent == 0 and zenoh_file == str(zenoh_conf)
    save_scenario(generators.paper_ring(5, seed=1), tmp_path / "ring.json")
    with pytest.raises(SwarmposeError, match="is a whole scenario; use --scenario"):
        classify_configs([str(tmp_path / "ring.json")])
    with pytest.raises(SwarmposeError, match="a second per-agent file"):
        classify_configs([str(agent), str(agent)])
    with pytest.raises(SwarmposeError, match="a second Zenoh configuration"):
        classify_configs([str(zenoh_conf), str(zenoh_conf)])
    with pytest.raises(SwarmposeError, match="missing.json5: no such file"):
        classify_configs([str(tmp_path / "missing.json5")])


def test_agent_command_rejects_ambiguous_or_missing_problem(run_cli, tmp_path):
    agent = _agent_file(tmp_path)
    save_scenario(generators.paper_ring(5, seed=1), tmp_path / "ring.json")
    code, _, err = run_cli("agent", "--config", agent, "--scenario", tmp_path / "ring.json", "--id", "0",
                           "--connect", "tcp/127.0.0.1:1")
    assert code == 1 and "replaces --scenario/--id" in err
    code, _, err = run_cli("agent", "--connect", "tcp/127.0.0.1:1")
    assert code == 1 and "give --scenario FILE --id I, or --config AGENT_FILE" in err
    code, _, err = run_cli("agent", "--config", agent)
    assert code == 1 and "no router to connect to" in err


@pytest.mark.processes
def test_a_team_runs_from_per_agent_files_alone(tmp_path):
    """Agents given only their own file (no scenario anywhere near them) converge as usual."""
    scenario = generators.paper_ring(5, seed=1)
    save_scenario(scenario, tmp_path / "ring.json")
    from swarmpose.tools.scenarios.split import split_scenario

    files = split_scenario(scenario, tmp_path / "agents")
    (tmp_path / "ring.json").unlink()
    ns = unique_namespace()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with ProcessGroup(str(tmp_path / "logs")) as group:
        router = group.start("router", ["router", "--listen", endpoint])
        group.wait_for_line(router, "listening on", 15)
        for path in files:
            group.start(path.stem, ["agent", "--config", str(path), "--connect", endpoint, "--namespace", ns])
        result = observe(ObserveOptions(namespace=ns, connect=(endpoint,), timeout_s=60, expected_agents=5),
                         abort=lambda: ", ".join(c.tail(2) for c in group.crashed()) or None)
        code, report = result.exit_code, result.report
    assert code == 0, report.get("aborted")
    assert report["converged"] and report["agents"] == 5
    assert wait_until_gone(ns, 5.0) == []
