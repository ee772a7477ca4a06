"""A team's estimate as a g2o pose graph: ``write_g2o(path, judge.graph, *judge.poses(estimates))`` of a
consensus team (raw directed measurements, no information matrices) and of a gauss-newton team (SE-Sync
weights) is a valid pose graph — our reader gives back the poses and measurements, GTSAM's readG2o reads
the same values and the same information, and ``swarmpose solve`` solves it to the judge's optimum."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gtsam
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmpose.families import Judge
from swarmpose.geometry import so2
from swarmpose.pgo.cost import sesync_cost
from swarmpose.pgo.pipeline import solve
from swarmpose.problem.graph import PoseGraph, isotropic_information
from swarmpose.problem.scenario import Scenario
from swarmpose.tools.formats.g2o import read_g2o, write_g2o
from swarmpose.tools.scenarios.generators import from_g2o, paper_ring
from tests.team_helpers import simulated_team
from tests.test_pgo_cost import random_graph


def trajectory_scenario(tmp_path: Path, dimension: int) -> Scenario:
    """A 30-pose trajectory graph with random weights, split into three robot-trajectory agents."""
    graph, _, _ = random_graph(np.random.default_rng(5), n=30, loops=20, d=dimension)
    write_g2o(tmp_path / "trajectory.g2o", graph)
    return from_g2o(tmp_path / "trajectory.g2o", agents=3)


TEAMS: dict[str, Callable[[Path], tuple[Scenario, str]]] = {
    "consensus-3d": lambda tmp: (paper_ring(5, seed=1), "consensus"),
    "consensus-2d": lambda tmp: (paper_ring(6, seed=2, dimension=2), "consensus"),
    "gauss-newton-ring": lambda tmp: (paper_ring(5, seed=1), "gauss-newton"),
    "gauss-newton-trajectories-3d": lambda tmp: (trajectory_scenario(tmp, 3), "gauss-newton"),
    "gauss-newton-trajectories-2d": lambda tmp: (trajectory_scenario(tmp, 2), "gauss-newton"),
}


@pytest.fixture(params=sorted(TEAMS))
def team_file(request: pytest.FixtureRequest, tmp_path: Path) -> tuple[Judge, dict[int, Any], Path]:
    """(judge, final estimates, the g2o file of the team's graph and poses) of a simulated team."""
    scenario, estimator = TEAMS[request.param](tmp_path)
    judge, estimates, _ = simulated_team(scenario, estimator)
    path = tmp_path / "team.g2o"
    write_g2o(path, judge.graph, *judge.poses(estimates))
    return judge, estimates, path


def test_our_reader_gives_back_the_poses_and_measurements(team_file: tuple[Judge, dict[int, Any], Path]) -> None:
    judge, estimates, path = team_file
    graph, (t, R) = judge.graph, judge.poses(estimates)
    back = read_g2o(path)
    assert (back.dimension, back.n, back.m, back.ids) == (graph.dimension, graph.n, graph.m, None)
    assert np.array_equal(back.i, graph.i) and np.array_equal(back.j, graph.j)
    assert np.array_equal(back.t, graph.t) and np.abs(back.R - graph.R).max() <= 1e-12
    assert np.allclose(back.kappa, graph.kappa, rtol=1e-12, atol=0) and np.allclose(back.tau, graph.tau, rtol=1e-12,
                                                                                    atol=0)
    assert back.initial_t is not None and back.initial_R is not None
    assert np.array_equal(back.initial_t, t) and np.abs(back.initial_R - R).max() <= 1e-12


def _gtsam_information(dimension: int, information: np.ndarray) -> np.ndarray:
    """g2o's information order (translation, rotation) in GTSAM's (rotation, translation)."""
    order = [3, 4, 5, 0, 1, 2] if dimension == 3 else [0, 1, 2]  # Pose2's tangent is (x, y, θ) too
    return information[np.ix_(order, order)]


def test_gtsam_reads_the_same_values(team_file: tuple[Judge, dict[int, Any], Path]) -> None:
    judge, estimates, path = team_file
    graph, (t, R) = judge.graph, judge.poses(estimates)
    d = graph.dimension
    factors, values = gtsam.readG2o(str(path), d == 3)
    assert factors.size() == graph.m and values.size() == graph.n
    for k in range(graph.n):
        pose: Any = values.atPose3(k) if d == 3 else values.atPose2(k)
        rotation = pose.rotation().matrix() if d == 3 else so2.exp(pose.theta())
        assert np.abs(np.asarray(pose.translation()) - t[k]).max() <= 1e-12
        assert np.abs(rotation - R[k]).max() <= 1e-12
    information = isotropic_information(d, graph.kappa, graph.tau)
    for k in range(graph.m):
        factor: Any = factors.at(k)
        assert list(factor.keys()) == [graph.i[k], graph.j[k]]
        measured = factor.measured()
        rotation = measured.rotation().matrix() if d == 3 else so2.exp(measured.theta())
        assert np.abs(np.asarray(measured.translation()) - graph.t[k]).max() <= 1e-12
        assert np.abs(rotation - graph.R[k]).max() <= 1e-12
        assert np.allclose(factor.noiseModel().information(), _gtsam_information(d, information[k]), rtol=1e-12)


def test_swarmpose_solve_solves_it_to_the_judges_optimum(
        team_file: tuple[Judge, dict[int, Any], Path], run_cli: Callable[..., tuple[int, str, str]],
        tmp_path: Path) -> None:
    """Started from the file's poses the solver's first cost is the team's; from its chordal start it
    ends at the centralized optimum of the judge's own graph (computed in memory, not from the file).
    (A consensus team's poses are no start for RS+PS: its equilibrium is far from the ML estimate.)"""
    judge, estimates, path = team_file
    runs: dict[str, list[str | Path]] = {"file": ["--init", "file"], "chordal": ["--out", tmp_path / "solution.g2o"]}
    reports = {}
    for name, flags in runs.items():
        code, _, err = run_cli("solve", path, *flags, "--json", tmp_path / f"{name}.json")
        assert code == 0, err
        reports[name] = json.loads((tmp_path / f"{name}.json").read_text())
    t, R = judge.poses(estimates)
    assert reports["file"]["initial_cost"] == pytest.approx(sesync_cost(judge.graph, t, R).total, rel=1e-9)
    optimum = solve(judge.graph, method="rs+ps").sesync.total
    assert reports["chordal"]["cost"] == pytest.approx(optimum, rel=1e-9, abs=1e-12)
    assert read_g2o(tmp_path / "solution.g2o").m == judge.graph.m


@settings(max_examples=30, deadline=None)
@given(dimension=st.sampled_from([2, 3]), seed=st.integers(0, 2**32 - 1))
def test_isotropic_information_reads_back_as_the_weights(dimension: int, seed: int) -> None:
    """For any positive κ, τ the reader's SE-Sync weights of the written information are κ, τ."""
    import tempfile

    rng = np.random.default_rng(seed)
    m = 4
    graph = PoseGraph(dimension=dimension, n=2, i=np.array([0, 1, 0, 1]), j=np.array([1, 0, 1, 0]),
                      t=rng.normal(size=(m, dimension)),
                      R=np.broadcast_to(np.eye(dimension), (m, dimension, dimension)).copy(),
                      kappa=10.0 ** rng.uniform(-6, 6, m), tau=10.0 ** rng.uniform(-6, 6, m))
    with tempfile.TemporaryDirectory() as tmp:
        write_g2o(Path(tmp) / "g.g2o", graph)
        back = read_g2o(Path(tmp) / "g.g2o")
    assert np.allclose(back.kappa, graph.kappa, rtol=1e-12, atol=0)
    assert np.allclose(back.tau, graph.tau, rtol=1e-12, atol=0)
