"""The simulator (swarmpose.tools.simulation.consensus): convergence sync/async, divergence, 2-D truth,
error to truth."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from swarmpose.consensus.consistency import yaw_windings
from swarmpose.consensus.problem import Problem, build_problem
from swarmpose.errors import SwarmposeError
from swarmpose.geometry import so2, so3
from swarmpose.problem.graph import PoseGraph
from swarmpose.tools.scenarios.generators import paper_ring, random_geometric
from swarmpose.tools.simulation.consensus import error_to_truth, run_async, run_sync
from swarmpose.tools.simulation.events import AsyncOptions

LOSSY = AsyncOptions(rate_spread=0.3, jitter=0.3, drop=0.1, delay=0.5, seed=3)


def truth_error(problem: Problem, t: np.ndarray, x: np.ndarray, measurements: PoseGraph) -> dict[str, Any]:
    """:func:`error_to_truth` of a scenario that has its truth: ``{statistic: {"rms", "max"}}``
    (and the ``alignment`` phrase)."""
    err = error_to_truth(problem, t, x, measurements)
    assert err is not None
    return err


@pytest.mark.parametrize("mode", ["rotation", "pose"])
@pytest.mark.parametrize("seed", [0, 1])
def test_rotation_and_pose_converge_sync_and_async(mode: str, seed: int) -> None:
    problem = build_problem(paper_ring(5, seed=seed), mode, "pairwise")
    sync = run_sync(problem, steps=2000, tol=1e-9)
    lossy = run_async(problem, steps=2000, tol=1e-9, options=LOSSY)
    for run in (sync, lossy):
        assert run.converged and run.final.consistent
        assert run.final.distance < 1e-9
    # Both schedules reach the same rotation formation (the set), up to the common offset.
    dx = (sync.x - sync.x.mean(axis=0)) - (lossy.x - lossy.x.mean(axis=0))
    assert np.abs(dx).max() < 1e-7


def test_async_translation_mode_converges_to_the_set() -> None:
    problem = build_problem(paper_ring(5, seed=2), "translation", "pairwise")
    run = run_async(problem, steps=2000, tol=1e-9, options=LOSSY)
    assert run.final.distance_t_set is not None  # measured in translation mode
    assert run.converged and run.final.distance_t_set < 1e-9


def test_law_3a_in_pose_mode_is_not_minimally_consistent() -> None:
    """The trap of (20): offsets cancel only if R̂_j = R̂_i R̃'_ij, which the rotation consensus misses."""
    problem = build_problem(paper_ring(5, seed=0), "pose", "pairwise", "3a")
    run = run_sync(problem, steps=600, tol=1e-9)
    assert not run.converged and not run.final.consistent
    assert run.final.delta_t is not None
    assert np.linalg.norm(run.final.delta_t.sum(axis=0)) > 1e-3


@pytest.mark.parametrize("mode", ["translation", "rotation", "pose"])
def test_raw_measurements_diverge_and_are_reported_inconsistent(mode: str) -> None:
    problem = build_problem(paper_ring(5, seed=0), mode, "raw")
    run = run_sync(problem, steps=300, tol=1e-9)
    assert not run.converged and not run.final.consistent
    drift_norm = np.linalg.norm(run.mean_t[-1] - run.mean_t[0]) + np.linalg.norm(run.mean_x[-1] - run.mean_x[0])
    assert drift_norm > 0.5


def test_sync_per_agent_and_vectorised_paths_agree() -> None:
    problem = build_problem(paper_ring(6, seed=4), "pose", "broken-edge")
    a = run_sync(problem, steps=80, tol=1e-300)
    b = run_sync(problem, steps=80, tol=1e-300, per_agent=True)
    np.testing.assert_allclose(a.t, b.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12)


def test_noise_free_translation_mode_recovers_the_truth() -> None:
    sc = random_geometric(15, seed=5, noise_t=0.0, noise_r_deg=0.0)
    problem = build_problem(sc, "translation", "pairwise")
    run = run_sync(problem, steps=5000, tol=1e-12)
    err = truth_error(problem, run.t, run.x, sc.measurements)
    assert err["translation_m"]["max"] < 1e-9 and err["rotation_deg"]["max"] < 1e-9


@settings(max_examples=8, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["ring", "geometric"]))
def test_2d_noise_free_equilibrium_is_the_truth_up_to_a_rigid_transform(seed: int, kind: str) -> None:
    """Remark 1: whenever the wrapped yaw differences close on every cycle."""
    if kind == "ring":
        sc = paper_ring(5, seed=seed, noise_t=0.0, noise_r_deg=0.0, dimension=2)
    else:
        sc = random_geometric(10, seed=seed, noise_t=0.0, noise_r_deg=0.0, dimension=2, spread_deg=80)
    assume(np.all(yaw_windings(sc.measurements) == 0))
    problem = build_problem(sc, "pose", "pairwise")
    run = run_sync(problem, steps=5000, tol=1e-12)
    assert run.converged
    err = truth_error(problem, run.t, run.x, sc.measurements)
    assert err["rotation_deg"]["max"] < 1e-8
    assert err["translation_m"]["max"] < 1e-9
    assert err["relative_rotation_deg"]["max"] < 1e-8


def test_2d_cycle_that_wraps_spreads_2pi_over_its_edges() -> None:
    """Yaws 2πk/5 on a 5-ring: every wrapped difference is +72°, the cycle winds once, δ_x = 0,
    so the yaw estimates agree and every edge's relative yaw is off by exactly 2π/5."""
    sc = paper_ring(5, seed=0, noise_t=0.0, noise_r_deg=0.0, dimension=2)
    R = so2.exp(2.0 * np.pi * np.arange(5) / 5)
    g = sc.measurements
    assert sc.truth_t is not None
    t = np.einsum("kba,kb->ka", R[g.i], sc.truth_t[g.j] - sc.truth_t[g.i])
    graph = dataclasses.replace(g, t=t, R=np.swapaxes(R[g.i], 1, 2) @ R[g.j])
    sc = dataclasses.replace(sc, measurements=graph, truth_R=R)
    assert np.abs(yaw_windings(sc.measurements)).tolist() == [1]
    problem = build_problem(sc, "pose", "pairwise")
    run = run_sync(problem, steps=5000, tol=1e-12)
    assert run.converged
    assert np.ptp(run.x) < 1e-9
    err = truth_error(problem, run.t, run.x, sc.measurements)
    assert err["relative_rotation_deg"]["rms"] == pytest.approx(72.0, abs=1e-7)
    assert err["relative_rotation_deg"]["max"] == pytest.approx(72.0, abs=1e-7)


def test_error_to_truth_is_frame_free() -> None:
    """Moving the estimate by any rigid transform leaves every reported error unchanged."""
    sc = paper_ring(5, seed=6)
    problem = build_problem(sc, "pose", "pairwise")
    run = run_sync(problem, steps=2000, tol=1e-10)
    base = truth_error(problem, run.t, run.x, sc.measurements)
    rng = np.random.default_rng(0)
    G, c = so3.random_rotations(rng), rng.normal(size=3)
    moved = truth_error(problem, run.t @ G.T + c, so3.log(G @ so3.exp(run.x)), sc.measurements)
    for key in ("rotation_deg", "translation_m", "relative_rotation_deg", "relative_translation_m"):
        assert moved[key]["rms"] == pytest.approx(base[key]["rms"], abs=1e-9)
    assert base["measurement_relative_rotation_deg"]["rms"] < 10.0


def test_simulator_rejects_bad_settings() -> None:
    sc = paper_ring(5, seed=0)
    with pytest.raises(SwarmposeError, match="no truth"):
        build_problem(dataclasses.replace(sc, truth_R=None), "translation")
    with pytest.raises(SwarmposeError, match="unknown mode"):
        build_problem(sc, "spin")
    problem = build_problem(sc)
    with pytest.raises(SwarmposeError, match="step size"):
        run_sync(problem, eps=-1.0)
    with pytest.raises(SwarmposeError, match="drop"):
        run_async(problem, options=AsyncOptions(drop=1.5))
