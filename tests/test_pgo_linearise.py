"""The PS linearisation: Jacobians against finite differences through the retraction, the
gradient against the objective's, and the sparse assembly on a pose subset against a dense loop."""

from __future__ import annotations

import numpy as np
import pytest

from swarmpose.geometry import so2, so3
from swarmpose.geometry.rotation import retract, s_vector, skew_jacobian
from swarmpose.pgo.cost import FULL, ISOTROPIC, full_residuals, objective
from swarmpose.pgo.laplacian import LaplacianSystem
from swarmpose.pgo.linalg import SparseCholesky
from swarmpose.pgo.linearise import LEVER_ESTIMATE, LEVER_MEASUREMENT, BlockSystem, Linearisation, linearise
from swarmpose.problem.graph import PoseGraph
from tests.test_pgo_cost import random_graph

H_STEP = 1e-6


def _perturbed(graph: PoseGraph, t: np.ndarray, R: np.ndarray, v: int, c: int,
               h: float) -> tuple[np.ndarray, np.ndarray]:
    d = graph.dimension
    x = np.zeros((graph.n, d + d * (d - 1) // 2))
    x[v, c] = h
    return t + x[:, :d], retract(R, x[:, d:])


@pytest.mark.parametrize("d", [2, 3])
def test_skew_jacobian_matches_finite_differences(d: int) -> None:
    rng = np.random.default_rng(7)
    E = so3.random_rotations(rng, 1)[0] if d == 3 else so2.random_rotations(rng, 1)[0]
    r = d * (d - 1) // 2
    basis = np.eye(r)
    hat = so3.hat if d == 3 else (lambda w: so2.hat(w[0]))
    numeric = np.column_stack([
        (s_vector(hat(H_STEP * basis[c]) @ E) - s_vector(hat(-H_STEP * basis[c]) @ E)) / (2 * H_STEP)
        for c in range(r)
    ])
    assert np.allclose(skew_jacobian(E), numeric, atol=1e-8)


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize(
    ("information", "lever"), [(ISOTROPIC, LEVER_ESTIMATE), (ISOTROPIC, LEVER_MEASUREMENT), (FULL, LEVER_ESTIMATE)]
)
def test_gradient_is_the_objective_gradient(d: int, information: str, lever: str) -> None:
    """2·Σ J_kᵀW_kr_k is ∇ of f (or F) in the (Δp, δ) chart: for f whichever lever arm is used
    (they differ only in the Hessian)."""
    rng = np.random.default_rng(11 + d)
    graph, t, R = random_graph(rng, d=d, rot_std=0.2, trans_std=0.3)
    t = t + rng.normal(0.0, 0.3, size=t.shape)
    free = np.ones(graph.n, dtype=bool)
    free[[0, 5]] = False
    b = d + d * (d - 1) // 2
    system = BlockSystem(graph.n, graph.i, graph.j, free, b)
    _, g = system.assemble(linearise(graph, t, R, information, lever))
    for v in (1, 7, graph.n - 1):
        for c in range(b):
            fp = objective(graph, *_perturbed(graph, t, R, v, c, H_STEP), information).total
            fm = objective(graph, *_perturbed(graph, t, R, v, c, -H_STEP), information).total
            numeric = (fp - fm) / (2 * H_STEP)
            assert 2 * g[system.column[v] * b + c] == pytest.approx(numeric, rel=1e-5, abs=1e-6)


@pytest.mark.parametrize("d", [2, 3])
def test_full_information_jacobian_matches_finite_differences(d: int) -> None:
    rng = np.random.default_rng(3 * d)
    graph, t, R = random_graph(rng, n=8, loops=6, d=d, rot_std=0.4, trans_std=0.5)
    lin = linearise(graph, t, R, FULL)
    b = lin.residual.shape[1]
    for k in (0, 3, graph.m - 1):
        for side, v in enumerate((graph.i[k], graph.j[k])):
            for c in range(b):
                plus = full_residuals(graph, *_perturbed(graph, t, R, v, c, H_STEP))[k]
                minus = full_residuals(graph, *_perturbed(graph, t, R, v, c, -H_STEP))[k]
                assert np.allclose(lin.jacobian[k, :, side * b + c], (plus - minus) / (2 * H_STEP), atol=1e-7)


def test_block_system_matches_a_dense_loop_on_a_subset() -> None:
    """Several fixed poses, parallel measurements: H and g equal a dense per-edge sum."""
    rng = np.random.default_rng(5)
    graph, t, R = random_graph(rng, n=12, loops=15)
    free = np.ones(graph.n, dtype=bool)
    free[[0, 3, 4]] = False
    lin = linearise(graph, t, R, ISOTROPIC)
    b = 6
    system = BlockSystem(graph.n, graph.i, graph.j, free, b)
    H, g = system.assemble(lin)
    H_dense = np.zeros((graph.n * b, graph.n * b))
    g_dense = np.zeros(graph.n * b)
    for k in range(graph.m):
        J, W, r = lin.jacobian[k], lin.weight[k], lin.residual[k]
        idx = np.r_[graph.i[k] * b : graph.i[k] * b + b, graph.j[k] * b : graph.j[k] * b + b]
        H_dense[np.ix_(idx, idx)] += J.T @ W @ J
        g_dense[idx] += J.T @ W @ r
    keep = np.repeat(free, b)
    assert np.allclose(H.toarray(), H_dense[np.ix_(keep, keep)], rtol=1e-12, atol=1e-10)
    assert np.allclose(g, g_dense[keep], rtol=1e-12, atol=1e-10)


def _dense_normal_equations(graph: PoseGraph, lin: Linearisation, free: np.ndarray,
                            b: int) -> tuple[np.ndarray, np.ndarray]:
    """H and g summed edge by edge into dense arrays, reduced to the free poses."""
    H = np.zeros((graph.n * b, graph.n * b))
    g = np.zeros(graph.n * b)
    for k in range(graph.m):
        J, W, r = lin.jacobian[k], lin.weight[k], lin.residual[k]
        idx = np.r_[graph.i[k] * b : graph.i[k] * b + b, graph.j[k] * b : graph.j[k] * b + b]
        H[np.ix_(idx, idx)] += J.T @ W @ J
        g[idx] += J.T @ W @ r
    keep = np.repeat(free, b)
    return H[np.ix_(keep, keep)], g[keep]


@pytest.mark.parametrize("d", [2, 3])
def test_block_values_at_their_elements_equal_the_dense_loop(d: int) -> None:
    """``assemble_blocks`` puts every element of H once, at ``elements``, with the dense per-edge sum's value;
    a factorisation from those elements, given in a shuffled order, solves like a dense solve."""
    rng = np.random.default_rng(7 + d)
    graph, t, R = random_graph(rng, n=12, loops=15, d=d)
    free = np.ones(graph.n, dtype=bool)
    free[[0, 5]] = False
    lin = linearise(graph, t, R, ISOTROPIC)
    b = d + (1 if d == 2 else 3)
    system = BlockSystem(graph.n, graph.i, graph.j, free, b)
    values, g = system.assemble_blocks(lin)
    rows, cols = system.elements
    H_ref, g_ref = _dense_normal_equations(graph, lin, free, b)
    assert len(set(zip(rows.tolist(), cols.tolist(), strict=True))) == rows.size
    H = np.zeros_like(H_ref)
    H[rows, cols] = values
    assert np.allclose(H, H_ref, rtol=1e-12, atol=1e-10)
    assert np.allclose(g, g_ref, rtol=1e-12, atol=1e-10)
    assert np.array_equal(system.blocks_csr(values).toarray(), H)
    shuffle = rng.permutation(rows.size)
    factor = SparseCholesky.from_elements(rows[shuffle], cols[shuffle], system.size, values[shuffle])
    expected = np.linalg.solve(H_ref, g_ref)
    assert np.allclose(factor.solve(g), expected, rtol=1e-9, atol=1e-12 * np.abs(expected).max())


def test_laplacians_sharing_one_analysis_solve_as_separate_ones() -> None:
    """τ- and κ-Laplacian on one symbolic analysis, solved alternately: the same values as two
    separate factorisations, bit for bit, and as a dense solve of the reduced weighted Laplacian."""
    rng = np.random.default_rng(11)
    graph, _, _ = random_graph(rng, n=15, loops=20)
    free = np.ones(graph.n, dtype=bool)
    free[0] = False
    tau = LaplacianSystem(graph.n, graph.i, graph.j, graph.tau, free)
    kappa = tau.reweighted(graph.kappa)
    alone = LaplacianSystem(graph.n, graph.i, graph.j, graph.kappa, free)
    c = rng.normal(size=(graph.m, 3))
    for system, weights in ((tau, graph.tau), (kappa, graph.kappa), (tau, graph.tau), (kappa, graph.kappa)):
        L = graph.laplacian(weights).toarray()[np.ix_(free, free)]
        A = graph.incidence(None).toarray()[:, free]
        expected = np.linalg.solve(L, A.T @ (weights[:, None] * c))
        assert np.allclose(system.solve(c), expected, rtol=1e-10, atol=1e-12)
    assert np.array_equal(kappa.solve(c), alone.solve(c))
    assert np.array_equal(tau.solve(c), LaplacianSystem(graph.n, graph.i, graph.j, graph.tau, free).solve(c))


def test_full_information_refuses_the_measurement_lever() -> None:
    graph, t, R = random_graph(np.random.default_rng(0), n=5, loops=2)
    with pytest.raises(ValueError, match="estimate lever"):
        linearise(graph, t, R, FULL, LEVER_MEASUREMENT)
