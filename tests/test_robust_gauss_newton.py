"""Distributed GNC-TLS in the gauss-newton block method (``--robust gnc-tls``, issue 17 item 3).

Truths: the centralized GNC-TLS (:func:`swarmpose.pgo.robust.solve_robust`) on the same measurements
for the rejected set; the seeded outlier listing of ``scenario corrupt`` (every outlier must be
rejected); the plain block method driven for the same rounds for the zero-outlier case; and each
agent's own copies of the separator measurements for the symmetry of the weights.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from swarmpose.gauss_newton.block.agent import BlockAgent, BlockOptions
from swarmpose.gauss_newton.robust.agent import RobustBlockAgent, TeamRobust
from swarmpose.gauss_newton.robust.ledger import ranks
from swarmpose.pgo.robust import RobustOptions, solve_robust
from swarmpose.problem.graph import PoseGraph
from swarmpose.problem.local_graph import measurement_graph
from swarmpose.problem.scenario import Scenario, save_scenario
from swarmpose.tools.formats.g2o import write_g2o
from swarmpose.tools.scenarios.corrupt import corrupt_scenario
from swarmpose.tools.scenarios.generators import from_g2o
from swarmpose.tools.scenarios.lattice import lattice
from swarmpose.tools.simulation.gauss_newton import build_team, simulate
from swarmpose.tools.simulation.reports import gauss_newton_report

RunCli = Callable[..., tuple[int, str, str]]

OMEGA = 1.8  # the Gauss–Seidel schedule's relaxation (reports.SCHEDULE_RELAXATION)


def lattice_scenario(tmp_path: Path, agents: int, fraction: float) -> tuple[Scenario, list[dict]]:
    """A 10 × 10 planar lattice split into ``agents`` strips, with ``fraction`` of its loop closures
    replaced by random relative poses (seed 1)."""
    graph, _, _ = lattice(100, 2, seed=3)
    path = tmp_path / "lattice.g2o"
    write_g2o(path, graph)
    scenario = from_g2o(path, agents)
    return corrupt_scenario(scenario, fraction, 1) if fraction else (scenario, [])


def pairs(graph: PoseGraph, rows: np.ndarray) -> list[tuple[int, int]]:
    return [(int(graph.i[k]), int(graph.j[k])) for k in rows]


@pytest.mark.parametrize("agents", [4, 8])
def test_rejected_set_is_the_centralized_one_and_weights_are_symmetric(tmp_path: Path, agents: int) -> None:
    scenario, outliers = lattice_scenario(tmp_path, agents, 0.1)
    graph = measurement_graph(scenario)
    central = solve_robust(graph, RobustOptions())
    doc = gauss_newton_report(scenario, robust=RobustOptions())
    assert doc["converged"] and doc["robust"]["done"]
    got = [(r["from"], r["to"]) for r in doc["rejected"]]
    assert all(r["weight"] == 0.0 for r in doc["rejected"])
    # the planted outliers (the listing indexes the scenario's measurements): the centralized solve, with
    # its maximum-consensus re-admission, rejects exactly them; the team rejects every one of them too, and
    # two inliers more, which its binary descent does not re-admit (docs/distributed.md, "Robust (GNC)")
    planted = {(int(scenario.measurements.i[o["edge"]]), int(scenario.measurements.j[o["edge"]])) for o in outliers}
    assert set(pairs(graph, central.rejected)) == planted
    assert planted <= set(got) and len(set(got) - planted) <= 2
    assert doc["robust"]["same_rejected_as_centralized"] == (set(got) == planted)
    w = np.array(doc["weights"])
    assert w.shape == (graph.m,) and set(np.unique(w)) <= {0.0, 1.0} and int((w == 0.0).sum()) == len(got)


def test_both_agents_of_every_separator_hold_the_same_weight(tmp_path: Path) -> None:
    scenario, _ = lattice_scenario(tmp_path, 4, 0.1)
    run = simulate(build_team(scenario), options=BlockOptions(relaxation=OMEGA), robust=TeamRobust(RobustOptions(), 4))
    assert run.converged and run.robust_agents is not None
    copies: dict[tuple[int, int, int], list[float]] = defaultdict(list)
    for agent in run.robust_agents:
        for key, w in zip(ranks(agent.ledger.gi, agent.ledger.gj), agent.w.tolist(), strict=True):
            copies[key].append(w)
    shared = [ws for ws in copies.values() if len(ws) == 2]
    assert len(shared) > 10 and any(ws[0] == 0.0 for ws in shared)  # separators, some of them rejected
    assert all(ws[0] == ws[1] for ws in shared)
    assert all(len(ws) in (1, 2) for ws in copies.values())


def test_every_measurement_has_exactly_one_decider(tmp_path: Path) -> None:
    scenario, _ = lattice_scenario(tmp_path, 8, 0.0)
    team = build_team(scenario)
    decided: dict[tuple[int, int, int], int] = defaultdict(int)
    for local in team.locals:
        agent = RobustBlockAgent(local, BlockOptions(), TeamRobust(RobustOptions(), 8))
        mine = np.flatnonzero(agent.ledger.mine)
        for key in ranks(agent.ledger.gi[mine], agent.ledger.gj[mine]):
            decided[key] += 1
            # the decider owns the end with the smaller pose id
            assert int(team.owner[min(key[0], key[1])]) == local.agent
    assert sorted(decided) == sorted(ranks(team.graph.i, team.graph.j)) and set(decided.values()) == {1}


def _drive(agents: list, rounds: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Seidel rounds in id order, each agent's messages delivered at once; the team's poses."""
    index = {a.agent: r for r, a in enumerate(agents)}
    for a in agents:
        for b in a.local.neighbours:
            agents[index[b]].receive(a.message(b))
    for _ in range(rounds):
        for a in agents:
            a.step()
            for b in a.local.neighbours:
                agents[index[b]].receive(a.message(b))
    t = np.concatenate([a.estimate()[0] for a in agents])
    R = np.concatenate([a.estimate()[1] for a in agents])
    return t, R


def test_zero_outliers_give_the_plain_run_exactly(tmp_path: Path) -> None:
    scenario, _ = lattice_scenario(tmp_path, 4, 0.0)
    team = build_team(scenario)
    options = BlockOptions(relaxation=OMEGA)
    run = simulate(team, options=options, robust=TeamRobust(RobustOptions(), 4))
    assert run.converged and run.robust_agents is not None
    assert all(a.done and a.updates == 0 and np.all(a.w == 1.0) for a in run.robust_agents)
    # the team's largest residual, flooded, is below c̄²: what the centralized GNC sees too
    assert solve_robust(team.graph).rejected.size == 0
    robust = [RobustBlockAgent(local, options, TeamRobust(RobustOptions(), 4)) for local in team.locals]
    plain = [BlockAgent(local, options) for local in team.locals]
    t_r, R_r = _drive(robust, run.rounds)
    t_p, R_p = _drive(plain, run.rounds)
    assert np.array_equal(t_r, t_p) and np.array_equal(R_r, R_p)
    assert np.array_equal(t_r, run.t) and np.array_equal(R_r, run.R)


def test_cli_reports_rejected_and_refuses_stray_flags(run_cli: RunCli, tmp_path: Path) -> None:
    scenario, _ = lattice_scenario(tmp_path, 4, 0.1)
    path, report = tmp_path / "s.json", tmp_path / "r.json"
    save_scenario(scenario, path)
    code, out, err = run_cli("simulate", path, "--estimator", "gauss-newton", "--robust", "gnc-tls", "--json", report,
                             "--quiet")
    assert code == 0, err
    doc = json.loads(report.read_text())
    central = solve_robust(measurement_graph(scenario))
    team = {(r["from"], r["to"]) for r in doc["rejected"]}
    assert set(pairs(measurement_graph(scenario), central.rejected)) <= team
    assert [(r["from"], r["to"]) for r in doc["rejected_centralized"]] == pairs(measurement_graph(scenario),
                                                                                central.rejected)
    assert doc["robust"]["weights_symmetric"]
    code, _, err = run_cli("simulate", path, "--estimator", "gauss-newton", "--trust-odometry", "--quiet")
    assert code != 0 and "--robust" in err and "Traceback" not in err
    code, _, err = run_cli("simulate", path, "--estimator", "gauss-newton", "--gn-method", "two-level", "--robust",
                           "gnc-tls", "--quiet")
    assert code != 0 and "block method" in err and "Traceback" not in err
