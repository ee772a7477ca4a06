"""Chordal, RS (Algorithm 1), PS (Algorithm 2) and the pipeline: exact recovery without noise,
closed forms against dense least squares, monotone decrease, poses held fixed, and the shared
datasets against GTSAM and the README's best costs."""

from __future__ import annotations

from collections.abc import Callable
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest

from swarmpose.errors import DisconnectedGraphError, SwarmposeError
from swarmpose.geometry import so2, so3
from swarmpose.pgo.chordal import chordal_rotations, positions
from swarmpose.pgo.cost import FULL, full_cost, sesync_cost
from swarmpose.pgo.pipeline import anchor_of, solve
from swarmpose.pgo.ps import pose_synchronisation
from swarmpose.pgo.rs import rotation_synchronisation
from swarmpose.problem.graph import PoseGraph
from swarmpose.tools.bench.solve import README_BEST, gtsam_problem, gtsam_solve
from swarmpose.tools.formats.g2o import read_g2o
from tests.test_pgo_cost import random_graph

ACCURACY = 1e-6


def _check_rotations(R: np.ndarray) -> None:
    (so3.check_rotation if R.shape[-1] == 3 else so2.check_rotation)(R, tol=1e-10)


def _free(n: int, *fixed: int) -> np.ndarray:
    free = np.ones(n, dtype=bool)
    free[list(fixed)] = False
    return free


@pytest.mark.parametrize("d", [2, 3])
def test_noise_free_graph_is_recovered_exactly(d: int) -> None:
    graph, t_true, R_true = random_graph(np.random.default_rng(d), d=d, rot_std=0.0, trans_std=0.0)
    free = _free(graph.n, 0)
    R = chordal_rotations(graph, R_true, free)
    assert np.allclose(R, R_true, atol=1e-10)
    assert np.allclose(positions(graph, R, t_true, free), t_true, atol=1e-9)
    solution = solve(graph)
    assert solution.cost.total < 1e-16
    assert np.allclose(solution.t, t_true, atol=1e-9)


@pytest.mark.parametrize("d", [2, 3])
def test_chordal_and_positions_solve_the_dense_least_squares(d: int) -> None:
    """Chordal (then projected) and (13) equal np.linalg.lstsq on the stacked weighted residuals."""
    rng = np.random.default_rng(20 + d)
    graph, t_true, R_true = random_graph(rng, n=10, loops=8, d=d, rot_std=0.3, trans_std=0.3)
    free = _free(graph.n, 0)
    dd = d * d
    # Unknowns: R_v[a, c] of v ≥ 1 at (v − 1)·d² + a·d + c; residual √κ (R_j − R_i R̃)[a, c].
    A = np.zeros((graph.m * dd, (graph.n - 1) * dd))
    b = np.zeros(graph.m * dd)
    for k in range(graph.m):
        w = np.sqrt(graph.kappa[k])
        i, j = graph.i[k], graph.j[k]
        for a in range(d):
            for c in range(d):
                row = k * dd + a * d + c
                terms = [(j, a, c, 1.0)] + [(i, a, e, -graph.R[k][e, c]) for e in range(d)]
                for v, ra, rc, coef in terms:
                    if v == 0:
                        b[row] -= w * coef * R_true[0][ra, rc]
                    else:
                        A[row, (v - 1) * dd + ra * d + rc] += w * coef
    dense = np.linalg.lstsq(A, b, rcond=None)[0].reshape(-1, d, d)
    R = chordal_rotations(graph, R_true, free)
    _check_rotations(R)
    assert np.array_equal(R[0], R_true[0])
    assert np.allclose(R[1:], (so3.project if d == 3 else so2.project)(dense), atol=1e-9)
    # Positions (13): dense least squares over t_1.., t_0 held.
    P = np.zeros((graph.m * d, (graph.n - 1) * d))
    q = np.zeros(graph.m * d)
    for k in range(graph.m):
        w = np.sqrt(graph.tau[k])
        target = R[graph.i[k]] @ graph.t[k]
        for v, sign in ((graph.j[k], 1.0), (graph.i[k], -1.0)):
            if v == 0:
                target = target - sign * t_true[0]
            else:
                P[k * d : k * d + d, (v - 1) * d : v * d] += sign * w * np.eye(d)
        q[k * d : k * d + d] = w * target
    expected = np.linalg.lstsq(P, q, rcond=None)[0].reshape(-1, d)
    assert np.allclose(positions(graph, R, t_true, free)[1:], expected, atol=1e-9)


@pytest.mark.parametrize("d", [2, 3])
def test_rs_lowers_the_rotation_cost_and_ps_the_cost(d: int) -> None:
    graph, t_true, R_true = random_graph(np.random.default_rng(40 + d), n=40, loops=60, d=d, rot_std=0.15,
                                         trans_std=0.2)
    anchor = anchor_of(graph)
    R0 = chordal_rotations(graph, anchor.R, anchor.free)
    rs = rotation_synchronisation(graph, R0, anchor.free)
    assert rs.converged and rs.max_delta <= 1e-7
    _check_rotations(rs.R)
    rot = lambda R: sesync_cost(graph, t_true, R).rotation  # noqa: E731
    assert rot(rs.R) <= rot(R0)
    t0 = positions(graph, rs.R, anchor.t, anchor.free)
    ps = pose_synchronisation(graph, t0, rs.R, anchor.free)
    assert ps.converged
    assert all(b <= a for a, b in pairwise(ps.costs))
    assert ps.costs[-1] == pytest.approx(sesync_cost(graph, ps.t, ps.R).total, rel=1e-12)


def test_ps_on_a_subset_keeps_the_others_fixed() -> None:
    """The distributed use: only some poses move; the others keep their values exactly."""
    graph, t_true, R_true = random_graph(np.random.default_rng(9), n=30, loops=40, rot_std=0.05, trans_std=0.1)
    full = solve(graph)
    free = np.zeros(graph.n, dtype=bool)
    free[10:20] = True
    t0 = full.t.copy()
    t0[free] += 0.3
    R0 = full.R.copy()
    R0[free] = so3.exp(np.full((10, 3), 0.05)) @ R0[free]
    ps = pose_synchronisation(graph, t0, R0, free, max_iterations=50)
    assert np.array_equal(ps.t[~free], t0[~free]) and np.array_equal(ps.R[~free], R0[~free])
    # The others at the optimum: PS on the subset returns to the optimum.
    assert ps.costs[-1] == pytest.approx(full.cost.total, rel=1e-9)


def test_full_information_reaches_a_stationary_point() -> None:
    from swarmpose.pgo.linearise import BlockSystem, linearise

    graph, _, _ = random_graph(np.random.default_rng(13), n=30, loops=40, rot_std=0.05, trans_std=0.1)
    solution = solve(graph, information=FULL, cost_threshold=0.0)
    assert solution.converged
    assert solution.cost.total == pytest.approx(full_cost(graph, solution.t, solution.R).total, rel=1e-12)
    assert solution.cost.total < solution.initial_cost.total
    anchor = anchor_of(graph)
    system = BlockSystem(graph.n, graph.i, graph.j, anchor.free, 6)
    _, g = system.assemble(linearise(graph, solution.t, solution.R, FULL))
    assert np.linalg.norm(g) < 1e-6


def test_bad_graphs_and_options_are_errors() -> None:
    graph, _, _ = random_graph(np.random.default_rng(1), n=6, loops=0)
    keep = graph.j != 3  # cut the chain between poses 2 and 3
    assert graph.information is not None  # random_graph gives every measurement one
    cut = PoseGraph(3, graph.n, graph.i[keep], graph.j[keep], graph.t[keep], graph.R[keep], graph.kappa[keep],
                    graph.tau[keep], graph.information[keep], graph.initial_t, graph.initial_R)
    with pytest.raises(DisconnectedGraphError, match="2 components"):
        solve(cut)
    with pytest.raises(SwarmposeError, match="initialisation itself"):
        solve(graph, "chordal", init="file")
    with pytest.raises(SwarmposeError, match="isotropic objective only"):
        solve(graph, information=FULL, lever="measurement")
    bare = PoseGraph(3, graph.n, graph.i, graph.j, graph.t, graph.R, graph.kappa, graph.tau)
    with pytest.raises(SwarmposeError, match="no VERTEX lines"):
        solve(bare, init="file")
    assert solve(bare).cost.total < 1.0  # chordal needs no guess: anchor at the identity


@pytest.mark.datasets
@pytest.mark.parametrize("name", ["parking-garage.g2o", "sphere2500.g2o"])
def test_rs_ps_beats_gtsam(dataset: Callable[[str], Path], name: str) -> None:
    """RS+PS ≤ GTSAM chordal + LM (precision 4κ / 2τ, i.e. ≈ f) and ≤ the README's best."""
    pytest.importorskip("gtsam")
    graph = read_g2o(dataset(name))
    solution = solve(graph)
    t, R, _ = gtsam_solve(graph, gtsam_problem(graph))
    _check_rotations(R)
    gtsam_cost = sesync_cost(graph, t, R).total
    assert solution.cost.total <= gtsam_cost * (1 + ACCURACY)
    assert solution.cost.total <= README_BEST[name] * (1 + ACCURACY)
    assert solution.converged


@pytest.mark.datasets
def test_intel_2d(dataset: Callable[[str], Path]) -> None:
    graph = read_g2o(dataset("intel.g2o"))
    solution = solve(graph)
    _check_rotations(solution.R)
    assert solution.cost.total <= 52.3482 * (1 + ACCURACY)
    chordal = solve(graph, "chordal")
    _check_rotations(chordal.R)
    assert solution.cost.total < chordal.cost.total
