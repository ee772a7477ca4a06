"""One agent of the gauss-newton estimator: its local graph, its block step, its chordal sweeps and
its messages — against the global cost, finite differences and the centralized chordal solvers."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmpose.errors import SwarmposeError
from swarmpose.gauss_newton.block.agent import BlockAgent, BlockOptions
from swarmpose.gauss_newton.block.chordal import DistributedChordal
from swarmpose.gauss_newton.block.step import BlockGaussNewton
from swarmpose.gauss_newton.messages import PoseState
from swarmpose.geometry import so3
from swarmpose.geometry.rotation import retract
from swarmpose.pgo.chordal import chordal_rotations, positions
from swarmpose.pgo.cost import sesync_cost
from swarmpose.pgo.noise import chain
from swarmpose.problem.graph import PoseGraph
from swarmpose.problem.local_graph import LocalGraph, build_local_graph
from tests.test_pgo_cost import random_graph


def _team(graph: PoseGraph, owner: np.ndarray, t: np.ndarray, R: np.ndarray) -> list[LocalGraph]:
    return [build_local_graph(graph, owner, a, t, R) for a in np.unique(owner)]


def _contiguous(n: int, agents: int) -> np.ndarray:
    return (np.arange(n) * agents // n).astype(np.int64)


def _foreign(local: LocalGraph, t: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return t[local.foreign], R[local.foreign]


def test_local_graphs_split_the_measurements_and_the_cost() -> None:
    """Internal measurements are in one local graph, separator ones in both; sends/receives match;
    Σ_A f_A = f + Σ_separator f_k (each separator counted twice)."""
    graph, t, R = random_graph(np.random.default_rng(1), n=30, loops=25)
    owner = _contiguous(graph.n, 3)
    team = _team(graph, owner, t, R)
    separator = owner[graph.i] != owner[graph.j]
    assert sum(loc.graph.m for loc in team) == graph.m + int(separator.sum())
    for a in team:
        assert a.neighbours == sorted(set(owner[a.foreign].tolist()))
        for b in a.neighbours:
            assert np.array_equal(a.sends[b], team[b].receives[a.agent])
    rng = np.random.default_rng(2)
    t_est = t + rng.normal(0, 0.5, t.shape)
    R_est = so3.exp(rng.normal(0, 0.3, (graph.n, 3))) @ R
    local_sum = sum(BlockGaussNewton(a, t_est[a.poses], R_est[a.poses]).local_cost(*_foreign(a, t_est, R_est))
                    for a in team)
    sep = PoseGraph(dimension=3, n=graph.n, i=graph.i[separator], j=graph.j[separator], t=graph.t[separator],
                    R=graph.R[separator], kappa=graph.kappa[separator], tau=graph.tau[separator])
    expected = sesync_cost(graph, t_est, R_est).total + sesync_cost(sep, t_est, R_est).total
    assert local_sum == pytest.approx(expected, rel=1e-12)


def test_a_disconnected_team_is_refused() -> None:
    graph, t, R = random_graph(np.random.default_rng(3), n=6, loops=0)
    keep = np.arange(graph.m) != 2  # chain 0-1-2 | 3-4-5
    cut = PoseGraph(dimension=3, n=6, i=graph.i[keep], j=graph.j[keep], t=graph.t[keep], R=graph.R[keep],
                    kappa=graph.kappa[keep], tau=graph.tau[keep])
    with pytest.raises(SwarmposeError, match="disconnected"):
        build_local_graph(cut, np.array([0, 0, 1, 1, 1, 1]), 1, t, R)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(4, 12), agents=st.integers(2, 3), loops=st.integers(0, 10),
       spread=st.floats(0.0, 3.0), stale=st.floats(0.0, 2.0), scale=st.floats(0.05, 1.95))
def test_the_block_update_never_increases_the_local_objective(seed: int, n: int, agents: int, loops: int,
                                                              spread: float, stale: float, scale: float) -> None:
    """At any estimate and any (stale) foreign values, f_A after the step ≤ f_A before; and since only
    the agent's poses moved, the global f changed by exactly as much."""
    rng = np.random.default_rng(seed)
    graph, t_true, R_true = random_graph(rng, n=n, loops=loops, rot_std=0.1, trans_std=0.2)
    owner = np.concatenate([np.arange(agents), rng.integers(0, agents, n - agents)])
    rng.shuffle(owner)
    t = t_true + rng.normal(0.0, spread + stale, t_true.shape)
    R = so3.exp(rng.normal(0.0, spread + stale, (n, 3))) @ R_true
    local = build_local_graph(graph, owner, int(owner[0]), t, R)
    block = BlockGaussNewton(local, local.initial_t, local.initial_R)
    ft, fR = _foreign(local, t, R)
    before_global = sesync_cost(graph, t, R).total
    for _ in range(3):
        report = block.step(ft, fR, scale)
        assert report.cost_after <= report.cost_before
        assert block.local_cost(ft, fR) == report.cost_after
    t_new, R_new = t.copy(), R.copy()
    t_new[local.poses], R_new[local.poses] = block.t, block.R
    change_local = block.local_cost(ft, fR) - BlockGaussNewton(local, t[local.poses], R[local.poses]).local_cost(ft, fR)
    change_global = sesync_cost(graph, t_new, R_new).total - before_global
    assert change_global == pytest.approx(change_local, rel=1e-9, abs=1e-9 * before_global)
    so3.check_rotation(block.R, tol=1e-10)


def test_repeated_block_steps_reach_the_block_minimiser() -> None:
    """With the neighbours held, the block iteration is Gauss–Newton on f_A: its limit has zero
    finite-difference gradient of the exact f_A over the agent's poses (t and left rotations)."""
    graph, t, R = random_graph(np.random.default_rng(5), n=20, loops=15, rot_std=0.05, trans_std=0.1)
    owner = _contiguous(graph.n, 2)
    t0, R0 = chain(graph)
    local = build_local_graph(graph, owner, 1, t0, R0)
    block = BlockGaussNewton(local, local.initial_t, local.initial_R)
    ft, fR = _foreign(local, t, R)
    for _ in range(30):
        block.step(ft, fR)
    h = 1e-6
    grad = np.zeros((local.k, 6))
    for v in range(local.k):
        for c in range(6):
            xi = np.zeros((local.k, 6))
            xi[v, c] = h
            plus = BlockGaussNewton(local, block.t + xi[:, :3], retract(block.R, xi[:, 3:])).local_cost(ft, fR)
            minus = BlockGaussNewton(local, block.t - xi[:, :3], retract(block.R, -xi[:, 3:])).local_cost(ft, fR)
            grad[v, c] = (plus - minus) / (2 * h)
    assert np.abs(grad).max() < 1e-6 * block.local_cost(ft, fR)


def test_distributed_chordal_equals_the_centralized_chordal_solution() -> None:
    """Block SOR sweeps converge to the fixed point of the same normal equations: after the block
    changes fall below 1e-14 the rotations equal swarmpose.pgo.chordal's (pose 0 held) and the positions
    equal (13) with pose 0 at the distributed value, to 1e-9 — the sweeps' residual distance
    (change·ρ/(1 − ρ), ρ < 0.9 here) plus rounding of the Cholesky solves."""
    graph, _, _ = random_graph(np.random.default_rng(7), n=60, loops=40, rot_std=0.05, trans_std=0.1)
    t0, R0 = chain(graph)
    owner = _contiguous(graph.n, 4)
    inits = [DistributedChordal(loc, loc.initial_t, loc.initial_R) for loc in _team(graph, owner, t0, R0)]
    M, t = R0.copy(), t0.copy()
    for _ in range(500):
        change = 0.0
        for c in inits:
            change = max(change, c.rotation_step(M[c.local.foreign], 1.5))
            M[c.local.poses] = c.M
        if change < 1e-14:
            break
    assert change < 1e-14
    free = np.arange(graph.n) != 0
    R_central = chordal_rotations(graph, R0, free)
    R = np.concatenate([c.finish_rotations() for c in inits])
    assert np.abs(R - R_central).max() < 1e-9
    for _ in range(500):
        change = 0.0
        for c in inits:
            change = max(change, c.translation_step(t[c.local.foreign], R[c.local.foreign], 1.5))
            t[c.local.poses] = c.t
        if change < 1e-14:
            break
    assert change < 1e-14
    assert np.abs(t - positions(graph, R, t, free)).max() < 1e-9 * np.abs(t).max()


def test_messages_keep_the_newest_version_and_the_receiver_takes_only_its_poses() -> None:
    graph, t, R = random_graph(np.random.default_rng(9), n=24, loops=20)
    owner = _contiguous(graph.n, 3)
    agents = [BlockAgent(loc, BlockOptions(init="given")) for loc in _team(graph, owner, t, R)]
    a, b = agents[0], agents[1]
    assert not b.ready
    broadcast = a.message(None)
    assert set(broadcast.ids.tolist()) == set().union(*(a.local.sends[c].tolist() for c in a.local.neighbours))
    assert broadcast.nbytes == broadcast.ids.size * 12 * 8
    assert b.receive(broadcast)
    assert not b.receive(broadcast)  # same version again
    slots = b.local.foreign_slots(b.local.receives[0])
    assert np.array_equal(b.foreign.t[slots], t[b.local.receives[0]])
    stale = PoseState(id=0, k=broadcast.k - 1, phase="gauss-newton", settled=False, ids=broadcast.ids,
                      t=broadcast.t + 1, R=broadcast.R)
    assert not b.receive(stale)
    assert np.array_equal(b.foreign.t[slots], t[b.local.receives[0]])
    ids, t_sep, R_sep = BlockGaussNewton(a.local, t[a.local.poses], R[a.local.poses]).separator(1)
    direct = a.message(1)
    assert np.array_equal(ids, direct.ids) and np.array_equal(t_sep, direct.t) and np.array_equal(R_sep, direct.R)


def test_the_block_step_survives_foreign_values_it_cannot_use() -> None:
    """Finite but absurd foreign values (the wire admits any finite float) make f_A overflow or
    the normal matrix numerically singular: the step is rejected or damped, never raises, and the
    agent's poses stay finite rotations; with the true foreign values it then recovers."""
    graph, t, R = random_graph(np.random.default_rng(5), n=20, loops=15, rot_std=0.05, trans_std=0.1)
    local = build_local_graph(graph, _contiguous(graph.n, 2), 1, t, R)
    block = BlockGaussNewton(local, local.initial_t, local.initial_R)
    ft, fR = _foreign(local, t, R)
    start = block.local_cost(ft, fR)
    with np.errstate(all="ignore"):
        for far in (1e150, 1e200, 1e300):
            report = block.step(np.full_like(ft, far), fR)
            assert report.cost_after <= report.cost_before
            assert np.all(np.isfinite(block.t))
            so3.check_rotation(block.R, tol=1e-10)
    for _ in range(10):
        block.step(ft, fR)
    assert block.local_cost(ft, fR) <= start


def test_a_singular_block_system_falls_back_to_a_damped_descent_direction() -> None:
    """When H does not factorise, the Levenberg–Marquardt system is solved instead: still a
    descent direction (gᵀH_μ⁻¹g > 0); a positive definite H is solved exactly."""
    graph, t, R = random_graph(np.random.default_rng(6), n=12, loops=6)
    local = build_local_graph(graph, _contiguous(graph.n, 2), 0, t, R)
    block = BlockGaussNewton(local, local.initial_t, local.initial_R)
    H = sp.random(6 * local.k, 6 * local.k, density=0.2, random_state=7, format="csr")
    H = sp.csr_matrix(H @ H.T + sp.eye(6 * local.k))
    g = np.random.default_rng(8).normal(size=6 * local.k)
    exact = block._solve(H, g)
    assert exact is not None
    assert np.allclose(exact, np.linalg.solve(H.toarray(), g), rtol=1e-9, atol=1e-12)
    singular = H.copy()
    singular.data[:] = 0.0
    singular.setdiag(np.r_[np.zeros(6), np.ones(6 * local.k - 6)])
    x = block._solve(singular, g)
    assert x is not None and np.all(np.isfinite(x)) and g @ x > 0
