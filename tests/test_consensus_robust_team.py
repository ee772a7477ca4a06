"""A real team (agent processes over Zenoh) with ``--robust pairwise`` on a scenario with known wrong
edges: the observer names exactly those edges under ``rejected``, and the team converges to the
simulator's Theorem 3 set of the kept edges — which it only reaches if every agent dropped the same
edges (a one-sided drop breaks minimal consistency and the mean drifts)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swarmpose.consensus.problem import build_problem, evaluate
from swarmpose.consensus.robust import from_noise
from swarmpose.problem.scenario import save_scenario
from swarmpose.tools.scenarios.corrupt import corrupt_scenario
from swarmpose.tools.scenarios.generators import random_geometric
from tests.runtime_helpers import spawn_team

pytestmark = pytest.mark.processes


def test_a_team_drops_the_wrong_edges_and_the_observer_names_them(tmp_path: Path) -> None:
    dirty, outliers = corrupt_scenario(random_geometric(8, 0), 0.1, 0)
    wrong = sorted({(min(o["from"], o["to"]), max(o["from"], o["to"])) for o in outliers})
    assert len(wrong) == 3
    path = tmp_path / "corrupted.json"
    save_scenario(dirty, path)
    proc, report = spawn_team(path, tmp_path, "--robust", "pairwise", "--tol", "1e-6", timeout=90.0)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert [(e["from"], e["to"]) for e in report["rejected"]] == wrong
    problem = build_problem(dirty, "pose", robust=from_noise(dirty.noise, 3))
    est = sorted(report["estimates"], key=lambda e: e["id"])
    t, x = np.array([e["t"] for e in est]), np.array([e["x"] for e in est])
    assert evaluate(problem, t, x, mean_preserving=False).distance < 1e-5
    # the non-robust target is far: the wrong edges moved it
    assert evaluate(build_problem(dirty, "pose"), t, x, mean_preserving=False).distance > 1e-2
