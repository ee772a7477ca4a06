"""Theorem 3 (swarmpose.consensus.equilibrium) against independent computations, the mean invariance and the drift."""

from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmpose.consensus import equilibrium
from swarmpose.consensus.equilibrium import Equilibrium, drift, is_minimally_consistent, minimal_violation
from swarmpose.consensus.law import locals_from_graph, stack
from swarmpose.consensus.problem import build_problem
from swarmpose.errors import DisconnectedGraphError
from swarmpose.problem.graph import laplacian
from swarmpose.tools.scenarios.generators import paper_ring, random_geometric
from swarmpose.tools.simulation.consensus import run_sync


def _paper_svd_set(L: np.ndarray, delta: np.ndarray, tb: np.ndarray) -> np.ndarray:
    """Eq. (9)/(11) literally: U Ψ Uᵀ δ from the SVD of L⊗I₃ (the last 3 columns span 1⊗ℝ³).

    Ψ = −Diag(1/λ_n·1₃ᵀ, …, 1/λ₂·1₃ᵀ, t̄_b) acts on Uᵀδ; the last block, whose input
    1-component of δ is zero under minimal consistency, is replaced by the free t̄_b.
    """
    n, d = delta.shape
    U, s, _ = np.linalg.svd(np.kron(L, np.eye(d)))
    y = U.T @ delta.reshape(-1)
    z = np.zeros_like(y)
    z[:-d] = -y[:-d] / s[:-d]
    z[-d:] = tb
    return (U @ z).reshape(n, d)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000), st.integers(4, 25))
def test_formation_matches_dense_pseudo_inverse_and_the_papers_svd(seed: int, n: int) -> None:
    sc = random_geometric(n, seed=seed)
    S = stack(locals_from_graph(sc.measurements))
    delta = S.translation_offsets(np.random.default_rng(seed).normal(size=(n, 3)))
    assert is_minimally_consistent(delta)
    eq = Equilibrium(n, S.edges)
    L = laplacian(n, S.edges[:, 0], S.edges[:, 1]).toarray()
    dense = -np.linalg.pinv(L) @ delta
    np.testing.assert_allclose(eq.formation(delta), dense, atol=1e-10)
    mean = np.array([0.3, -1.0, 2.0])
    point = eq.point(delta, mean)
    paper = _paper_svd_set(L, delta, np.zeros(3))
    np.testing.assert_allclose(point - mean, paper - paper.mean(axis=0), atol=1e-10)
    np.testing.assert_allclose(L @ point, -delta, atol=1e-10)


def test_the_dense_and_the_sparse_solutions_agree(monkeypatch: pytest.MonkeyPatch) -> None:
    """Both ways of forming −L⁺δ, on one graph either side of the cut (with repeated edges and a
    self-loop in it)."""
    sc = random_geometric(60, seed=4)
    edges = np.vstack([sc.edges, sc.edges[:5], [[7, 7]]])
    delta = np.random.default_rng(1).normal(size=(60, 3))
    delta -= delta.mean(axis=0)
    dense = Equilibrium(60, edges).formation(delta)
    monkeypatch.setattr(equilibrium, "DENSE_MAX_VERTICES", 10)
    sparse = Equilibrium(60, edges).formation(delta)
    np.testing.assert_allclose(dense, sparse, atol=1e-10)


def test_distances_to_the_set_and_to_the_point() -> None:
    sc = random_geometric(12, seed=9)
    S = stack(locals_from_graph(sc.measurements))
    delta = S.rotation_offsets()
    eq = Equilibrium(12, S.edges)
    L = laplacian(12, S.edges[:, 0], S.edges[:, 1]).toarray()
    shape = -np.linalg.pinv(L) @ delta
    rng = np.random.default_rng(0)
    state = shape + np.array([1.0, 2.0, 3.0]) + 1e-3 * rng.normal(size=(12, 3))
    # Independent: minimise over the free offset c by least squares on the stacked system.
    A = np.kron(np.ones((12, 1)), np.eye(3))
    c = np.linalg.lstsq(A, (state - shape).reshape(-1), rcond=None)[0]
    nearest = shape + c
    expected = np.linalg.norm(state - nearest) / np.linalg.norm(nearest)
    assert eq.distance_to_set(state, delta) == pytest.approx(expected, rel=1e-9)
    point = shape + np.array([1.0, 2.0, 2.0])
    expected_point = np.linalg.norm(state - point) / np.linalg.norm(point)
    assert eq.distance_to_point(state, delta, [1.0, 2.0, 2.0]) == pytest.approx(expected_point, rel=1e-9)


def test_sparse_solve_at_n_1500() -> None:
    sc = random_geometric(1500, seed=2)
    delta = np.random.default_rng(0).normal(size=(1500, 3))
    delta -= delta.mean(axis=0)
    start = time.perf_counter()
    eq = Equilibrium(1500, sc.edges)
    y = eq.formation(delta)
    assert time.perf_counter() - start < 5.0
    L = laplacian(1500, sc.edges[:, 0], sc.edges[:, 1])
    assert np.abs(L @ y + delta).max() < 1e-10 * np.abs(delta).max()
    assert np.abs(y.mean(axis=0)).max() < 1e-12


def test_translation_mode_converges_to_the_theorem_3_point_and_keeps_the_mean() -> None:
    sc = paper_ring(5, seed=0)
    problem = build_problem(sc, "translation", "pairwise")
    run = run_sync(problem, steps=2000, tol=1e-12)
    assert run.converged
    # Independent: the least-squares solution of t_j − t_i = R_i t̃'_ij with the initial mean.
    S = problem.stacked
    assert sc.truth_R is not None
    rows = []
    rhs = []
    for a, b, off in zip(S.agent, S.neighbour, S.t_offset, strict=True):
        row = np.zeros(5)
        row[b], row[a] = 1.0, -1.0
        rows.append(row)
        rhs.append(sc.truth_R[a] @ off)
    rows.append(np.ones(5) / 5)
    rhs.append(sc.initial_t.mean(axis=0))
    expected = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
    assert np.linalg.norm(run.t - expected) / np.linalg.norm(expected) < 1e-9
    np.testing.assert_allclose(run.t.mean(axis=0), sc.initial_t.mean(axis=0), rtol=0, atol=1e-12)
    for mean in run.mean_t:
        np.testing.assert_allclose(mean, sc.initial_t.mean(axis=0), rtol=0, atol=1e-12)


@pytest.mark.parametrize("law", ["21", "3a"])
def test_broken_edge_drift_is_predicted(law: str) -> None:
    """Acceptance: measured drift within 1 % of −(ε/n)Σδ (it is exact for translations)."""
    problem = build_problem(paper_ring(5, seed=1), "translation", "broken-edge", law)
    run = run_sync(problem, steps=400, tol=1e-12)
    assert not run.converged and not run.final.consistent
    assert run.final.delta_t is not None and problem.truth_R is not None
    predicted = drift(run.final.delta_t, run.eps)
    measured, _ = run.measured_drift()
    assert np.linalg.norm(measured - predicted) < 0.01 * np.linalg.norm(predicted)
    assert np.linalg.norm(measured - predicted) < 1e-9 * np.linalg.norm(predicted)
    # Only the broken pair fails to cancel: Σδ = w·0.025·R_0·m with m agent 0's unbroken offset
    # towards agent 1 (t̃_01 for (21), which weighs it by w = ½; t̃'_01 for (3a), w = 1).
    loc = problem.locals[0]
    weight, broken = (0.5, loc.t_mine[0]) if law == "21" else (1.0, loc.t_offset[0])
    expected_sum = weight * 0.025 * problem.truth_R[0] @ (broken / 1.025)
    np.testing.assert_allclose(run.final.delta_t.sum(axis=0), expected_sum, atol=1e-12)


def test_2d_rotation_drift_is_exact() -> None:
    problem = build_problem(paper_ring(5, seed=2, dimension=2), "rotation", "broken-edge")
    run = run_sync(problem, steps=300, tol=1e-12)
    _, measured = run.measured_drift()
    assert run.final.delta_x is not None
    predicted = drift(run.final.delta_x, run.eps)
    assert np.linalg.norm(measured - predicted) < 1e-9 * np.linalg.norm(predicted)


def test_minimal_violation_and_disconnected_graph() -> None:
    assert minimal_violation(np.array([[1.0, 2.0], [-1.0, -2.0]])) == 0.0
    assert not is_minimally_consistent(np.array([[1.0, 0.0], [0.0, 0.0]]))
    with pytest.raises(DisconnectedGraphError):
        Equilibrium(4, np.array([[0, 1], [2, 3]]))
