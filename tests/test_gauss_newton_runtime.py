"""The gauss-newton estimator as real agent processes over Zenoh: the team reaches the cost
of the centralized RS+PS solver, which the observer computes from the gathered measurements."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swarmpose.problem.scenario import save_scenario
from swarmpose.tools.scenarios import generators
from tests.runtime_helpers import spawn_team

pytestmark = pytest.mark.processes


def _spawn_gn(path: Path, tmp_path: Path, timeout: float = 90.0) -> dict:
    proc, report = spawn_team(path, tmp_path, "--estimator", "gauss-newton", timeout=timeout, gone_within=8.0)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return report


def test_four_robot_split_reaches_the_centralized_cost(tmp_path):
    scenario = generators.grid(6, 4, seed=2, noise_t=0.05, noise_r_deg=2.0)
    scenario.owner = (np.arange(scenario.n) * 4 // scenario.n).astype(np.int64)  # 4 trajectories of 6 poses
    path = tmp_path / "grid4.json"
    save_scenario(scenario, path)
    report = _spawn_gn(path, tmp_path)
    assert report["estimator"] == "gauss-newton" and report["agents"] == 4
    # the team may end a hair below the centralized solver's own stopping point (rounding)
    assert report["cost_centralized"] > 0 and -1e-9 < report["relative_gap"] < 1e-6
    assert sorted(len(e["poses"]) for e in report["estimates"]) == [6, 6, 6, 6]


def test_one_pose_per_agent_team_has_the_centralized_accuracy_not_the_consensus_bias(tmp_path):
    scenario = generators.random_geometric(12, seed=4, noise_t=0.05, noise_r_deg=2.0)
    path = tmp_path / "rg12.json"
    save_scenario(scenario, path)
    report = _spawn_gn(path, tmp_path)
    assert -1e-9 < report["relative_gap"] < 1e-6
    err = report["error_to_truth"]
    noise = err["measurement_relative_rotation_deg"]["rms"]
    # at the maximum-likelihood solution the edge-wise error is of the order of the noise;
    # the consensus equilibrium of such a team is off by tens of degrees (README)
    assert err["relative_rotation_deg"]["rms"] < 2.0 * noise


def test_two_level_method_reaches_the_centralized_cost_over_real_processes(tmp_path):
    """The lock-step two-level method (--gn-method two-level, as fast as messages come) on the same
    4-robot split; a one-pose-per-agent team, whose agent 0 holds only the anchor (no unknowns)."""
    scenario = generators.grid(6, 4, seed=2, noise_t=0.05, noise_r_deg=2.0)
    scenario.owner = (np.arange(scenario.n) * 4 // scenario.n).astype(np.int64)
    path = tmp_path / "grid4.json"
    save_scenario(scenario, path)
    proc, report = spawn_team(path, tmp_path, "--estimator", "gauss-newton", "--gn-method", "two-level",
                              "--rate", "0", timeout=60.0, gone_within=8.0)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert -1e-9 < report["relative_gap"] < 1e-6
    ring = tmp_path / "ring5.json"
    save_scenario(generators.paper_ring(5, seed=1), ring)
    proc, report = spawn_team(ring, tmp_path, "--estimator", "gauss-newton", "--gn-method", "two-level",
                              "--rate", "0", timeout=60.0, gone_within=8.0)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert -1e-9 < report["relative_gap"] < 1e-6
