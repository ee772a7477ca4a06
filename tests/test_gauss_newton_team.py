"""The gauss-newton team in the simulator: it reaches the centralized RS+PS cost, the schedules
behave as docs/distributed.md says, and one-pose-per-agent teams get the centralized accuracy."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from swarmpose.consensus.problem import build_problem
from swarmpose.gauss_newton.block.agent import BlockOptions
from swarmpose.pgo.noise import chain
from swarmpose.pgo.pipeline import solve
from swarmpose.problem.graph import PoseGraph
from swarmpose.problem.scenario import Scenario
from swarmpose.tools.formats.g2o import read_g2o
from swarmpose.tools.scenarios.generators import grid, paper_ring, random_geometric
from swarmpose.tools.simulation.consensus import run_sync
from swarmpose.tools.simulation.events import AsyncOptions
from swarmpose.tools.simulation.gauss_newton import Team, simulate, team_from_graph
from swarmpose.tools.simulation.reports import gauss_newton_report
from tests.test_consensus_simulator import truth_error
from tests.test_pgo_cost import random_graph

GAP = 1e-6


def trajectory_team(seed: int = 11, n: int = 80, agents: int = 4) -> tuple[Team, float]:
    """A random trajectory graph of n poses split into ``agents`` contiguous blocks, from its
    odometry guess, and its RS+PS optimal cost (also used by ``tests/test_two_level.py``)."""
    graph, _, _ = random_graph(np.random.default_rng(seed), n=n, loops=50, rot_std=0.05, trans_std=0.1)
    t0, R0 = chain(graph)  # odometry guess
    owner = (np.arange(n) * agents // n).astype(np.int64)
    return team_from_graph(graph, owner, t0, R0), solve(graph, "rs+ps").sesync.total


@pytest.mark.parametrize("schedule, relaxation", [("gauss-seidel", 1.8), ("async", 1.8), ("jacobi", 0.5)])
def test_a_four_agent_trajectory_split_reaches_the_centralized_cost(schedule: str, relaxation: float) -> None:
    """From the odometry guess, via the distributed chordal start; in the Gauss–Newton phase the
    cost never rises under Gauss–Seidel and delay-free asynchronous updates (block coordinate descent)."""
    team, f_star = trajectory_team()
    run = simulate(team, schedule, BlockOptions(relaxation=relaxation), max_rounds=1000, target=f_star)
    assert run.converged and run.gaps[-1] <= GAP
    assert run.phase_from["rotation"] == 0 < run.phase_from["translation"] < run.phase_from["gauss-newton"]
    if schedule != "jacobi":
        assert run.increases == 0
    if schedule != "async":  # one message per neighbour at start-up and per round, 12 float64 a pose
        per_round = np.array([sum(len(loc.sends[b]) for b in loc.neighbours) for loc in team.locals]) * 96
        assert np.array_equal(run.bytes_sent, per_round * (run.rounds + 1))


def test_stale_values_and_lost_messages_still_converge() -> None:
    """Delays of up to two update periods and 10 % lost messages: plain updates (ω = 1) converge;
    in the ordered mode the run is Gauss–Seidel whatever the delays — the cost never rises, even
    over-relaxed."""
    team, f_star = trajectory_team(seed=12)
    options = AsyncOptions(delay=1.0, drop=0.1, seed=3)
    plain = simulate(team, "async", BlockOptions(), max_rounds=1500, target=f_star, async_options=options)
    assert plain.converged and plain.gaps[-1] <= GAP
    ordered = simulate(team, "async", BlockOptions(relaxation=1.8, ordered=True), max_rounds=1500, target=f_star,
                       async_options=options)
    assert ordered.converged and ordered.gaps[-1] <= GAP and ordered.increases == 0


def test_plain_jacobi_keeps_the_bipartite_mode_and_half_damping_removes_it() -> None:
    """Two agents, one pose each, one offset: each block solve alone zeroes the residual, both
    together flip its sign — the eigenvalue 2 of D⁻¹H — so the cost never moves; with ω = ½ it is 0
    after one round, as after one Gauss–Seidel round."""
    eye = np.broadcast_to(np.eye(3), (2, 3, 3)).copy()
    graph = PoseGraph(dimension=3, n=2, i=np.array([0, 1]), j=np.array([1, 0]), t=np.array([[1.0, 0, 0], [-1.0, 0, 0]]),
                      R=eye, kappa=np.ones(2), tau=np.ones(2))
    team = team_from_graph(graph, np.array([0, 1]), np.zeros((2, 3)), eye)
    plain = simulate(team, "jacobi", BlockOptions(init="given", relaxation=1.0), max_rounds=10)
    assert plain.costs == pytest.approx([2.0] * 11)
    damped = simulate(team, "jacobi", BlockOptions(init="given", relaxation=0.5), max_rounds=10)
    seidel = simulate(team, "gauss-seidel", BlockOptions(init="given", relaxation=1.0), max_rounds=10)
    assert damped.costs[1] < 1e-20 and seidel.costs[1] < 1e-20


def test_a_planar_team_reaches_the_centralized_cost() -> None:
    """The same code in 2-D (δ = sinθ, 3×3 blocks): a 6×4 grid in four trajectories of six poses."""
    scenario = grid(6, 4, seed=2, noise_t=0.05, noise_r_deg=2.0, dimension=2)
    scenario.owner = (np.arange(scenario.n) * 4 // scenario.n).astype(np.int64)
    report = gauss_newton_report(scenario)
    assert report["converged"] and report["relative_gap"] <= GAP
    assert report["bytes_per_agent"]["mean"] % 48 == 0  # 6 float64 a pose in 2-D


@pytest.mark.datasets
def test_four_agents_on_the_first_300_poses_of_sphere2500(dataset: Callable[[str], Path]) -> None:
    g = read_g2o(dataset("sphere2500.g2o"))
    assert g.initial_t is not None and g.initial_R is not None
    n = 300
    keep = (g.i < n) & (g.j < n)
    graph = PoseGraph(dimension=3, n=n, i=g.i[keep], j=g.j[keep], t=g.t[keep], R=g.R[keep], kappa=g.kappa[keep],
                      tau=g.tau[keep])
    team = team_from_graph(graph, (np.arange(n) * 4 // n).astype(np.int64), g.initial_t[:n], g.initial_R[:n])
    f_star = solve(graph, "rs+ps").sesync.total
    run = simulate(team, "gauss-seidel", BlockOptions(relaxation=1.8), max_rounds=400, target=f_star)
    assert run.converged and abs(run.gaps[-1]) <= GAP and run.increases == 0


TEAMS = [random_geometric(12, seed=4, noise_t=0.05, noise_r_deg=2.0), paper_ring(5, seed=1)]


@pytest.mark.parametrize("scenario", TEAMS, ids=["random-geometric-12", "paper-ring-5"])
def test_one_pose_per_agent_teams_get_the_centralized_accuracy(scenario: Scenario) -> None:
    """Uniformly random orientations: the team's errors to the truth are the maximum-likelihood
    solution's (RS+PS on the same measurements)."""
    report = gauss_newton_report(scenario)
    assert report["converged"] and report["relative_gap"] <= GAP
    assert json.loads(json.dumps(report))["estimator"] == "gauss-newton" and len(report["estimates"]) == scenario.n
    mine, central = report["error_to_truth"], report["error_to_truth_centralized"]
    for key in ("rotation_deg", "translation_m", "relative_rotation_deg", "relative_translation_m"):
        assert mine[key]["rms"] == pytest.approx(central[key]["rms"], rel=1e-2)


def test_the_random_geometric_team_is_free_of_the_consensus_bias() -> None:
    """The issue's team (12 agents, 2° noise): the consensus equilibrium is off by about 100° edge-wise,
    the gauss-newton team by less than the measurements."""
    scenario = random_geometric(12, seed=4, noise_t=0.05, noise_r_deg=2.0)
    problem = build_problem(scenario)
    consensus = run_sync(problem, steps=10000, tol=1e-9)
    biased = truth_error(problem, consensus.t, consensus.x, scenario.measurements)["relative_rotation_deg"]["rms"]
    mine = gauss_newton_report(scenario)["error_to_truth"]
    assert mine["relative_rotation_deg"]["rms"] < mine["measurement_relative_rotation_deg"]["rms"] < 5.0
    assert biased > 50.0
