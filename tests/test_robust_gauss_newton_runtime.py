"""``--robust gnc-tls`` over real gauss-newton agent processes.

Truths: the simulator's ``gauss-seidel`` run of the same team (the rounds make the run over processes
that run exactly, whatever the timing: :mod:`swarmpose.gauss_newton.robust.agent`, "Rounds"), so
the team must pass through the simulator's stages and end with its set; and the centralized GNC-TLS
(:func:`swarmpose.pgo.robust.solve_robust`) on the same measurements for the rejected set.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from swarmpose.pgo.robust import RobustOptions, solve_robust
from swarmpose.problem.local_graph import measurement_graph
from swarmpose.problem.scenario import save_scenario
from swarmpose.tools.formats.g2o import write_g2o
from swarmpose.tools.scenarios.corrupt import corrupt_scenario
from swarmpose.tools.scenarios.generators import from_g2o
from swarmpose.tools.scenarios.lattice import lattice
from swarmpose.tools.simulation.reports import gauss_newton_report
from tests.runtime_helpers import spawn_team

pytestmark = pytest.mark.processes


@pytest.mark.parametrize(("poses", "agents", "fraction", "planted"), [(36, 4, 0.2, 10), (100, 8, 0.1, 16)])
def test_the_team_rejects_the_centralized_set_with_the_simulators_weights(
        tmp_path: Path, poses: int, agents: int, fraction: float, planted: int) -> None:
    graph, _, _ = lattice(poses, 2, seed=3)
    write_g2o(tmp_path / "lattice.g2o", graph)
    scenario, outliers = corrupt_scenario(from_g2o(tmp_path / "lattice.g2o", agents), fraction, 1)
    path = tmp_path / "corrupted.json"
    save_scenario(scenario, path)
    proc, report = spawn_team(path, tmp_path, "--estimator", "gauss-newton", "--robust", "gnc-tls", timeout=150.0,
                              gone_within=8.0)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    g = measurement_graph(scenario)
    central = solve_robust(g)
    assert len(outliers) == planted and central.rejected.size == planted
    assert sorted((r["from"], r["to"]) for r in report["rejected"]) == sorted(
        (int(g.i[k]), int(g.j[k])) for k in central.rejected)
    assert all(r["weight"] == 0.0 for r in report["rejected"]) and report["robust"]["done"]
    simulated = gauss_newton_report(scenario, robust=RobustOptions(), max_rounds=20000)
    assert simulated["converged"] and simulated["robust"]["done"]
    # the same stages as the simulator's run, the same set; every weight binary (the judge's order)
    def by_pair(entries: list[dict]) -> list[dict]:
        return sorted(entries, key=lambda r: (r["from"], r["to"]))

    assert report["robust"]["stage"] == simulated["robust"]["stage"]
    assert by_pair(report["rejected"]) == by_pair(simulated["rejected"])
    assert sorted(report["weights"]) == sorted(simulated["weights"]) and set(report["weights"]) == {0.0, 1.0}
    # judged against the RS+PS optimum of the team's own weighted graph
    assert report["verdict"] == "converged" and abs(report["relative_gap"]) < 1e-6
