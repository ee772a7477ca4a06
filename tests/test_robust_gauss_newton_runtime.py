"""``--robust gnc-tls`` over real gauss-newton agent processes: the observer's ``rejected`` is the
set the centralized GNC-TLS (:func:`swarmpose.pgo.robust.solve_robust`) rejects on the same graph."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarmpose.pgo.robust import solve_robust
from swarmpose.problem.local_graph import measurement_graph
from swarmpose.problem.scenario import save_scenario
from swarmpose.tools.formats.g2o import write_g2o
from swarmpose.tools.scenarios.corrupt import corrupt_scenario
from swarmpose.tools.scenarios.generators import from_g2o
from swarmpose.tools.scenarios.lattice import lattice
from tests.runtime_helpers import spawn_team

pytestmark = pytest.mark.processes


def test_four_agents_reject_the_centralized_set(tmp_path: Path) -> None:
    graph, _, _ = lattice(36, 2, seed=3)
    write_g2o(tmp_path / "lattice.g2o", graph)
    scenario, outliers = corrupt_scenario(from_g2o(tmp_path / "lattice.g2o", 4), 0.2, 1)
    path = tmp_path / "corrupted.json"
    save_scenario(scenario, path)
    proc, report = spawn_team(path, tmp_path, "--estimator", "gauss-newton", "--robust", "gnc-tls", timeout=110.0,
                              gone_within=8.0)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    g = measurement_graph(scenario)
    central = solve_robust(g)
    assert len(outliers) == 10 and central.rejected.size >= 10
    assert sorted((r["from"], r["to"]) for r in report["rejected"]) == sorted(
        (int(g.i[k]), int(g.j[k])) for k in central.rejected)
    assert all(r["weight"] == 0.0 for r in report["rejected"]) and report["robust"]["done"]
    # judged against the RS+PS optimum of the team's own weighted graph
    assert report["verdict"] == "converged" and abs(report["relative_gap"]) < 1e-6
    assert len(report["weights"]) == g.m
