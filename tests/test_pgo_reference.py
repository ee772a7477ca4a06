"""The optimised pipeline (shared sparsity pattern, binned assembly, closed-form normal equations of f)
against a straightforward reference: dense normal equations summed edge by edge and solved with
``np.linalg.solve``, Algorithms 1 and 2 written out as in the paper.  Same cost, poses and iteration
counts on random small graphs with one or several anchored poses."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from swarmpose.geometry.rotation import cross, project, retract, rotation_dim, s_vector
from swarmpose.pgo.cost import ISOTROPIC
from swarmpose.pgo.isotropic import IsotropicSystem
from swarmpose.pgo.linearise import LEVER_ESTIMATE, LEVER_MEASUREMENT, BlockSystem, linearise
from swarmpose.pgo.pipeline import anchor_of, solve
from swarmpose.pgo.ps import COST_THRESHOLD, MAX_HALVINGS
from swarmpose.pgo.rs import DELTA_THRESHOLD, MAX_ITERATIONS
from swarmpose.problem.graph import PoseGraph
from tests.test_pgo_cost import loop_cost, random_graph

RELATIVE = 1e-9


class _Dense:
    """Dense normal equations over the free poses, summed one measurement at a time."""

    def __init__(self, graph: PoseGraph, free: np.ndarray, block: int) -> None:
        self.graph, self.block = graph, block
        self.column = np.full(graph.n, -1)
        self.column[free] = np.arange(int(free.sum()))
        size = int(free.sum()) * block
        self.H, self.g = np.zeros((size, size)), np.zeros((size, 0))

    def add(self, k: int, J: np.ndarray, W: np.ndarray, r: np.ndarray) -> None:
        """Measurement k's ``JᵀWJ`` and ``JᵀWr`` (J on ``[x_i, x_j]``, r ``(rows, q)``)."""
        if self.g.shape[1] != r.shape[1]:
            self.g = np.zeros((self.H.shape[0], r.shape[1]))
        b = self.block
        for p, v in enumerate((self.graph.i[k], self.graph.j[k])):
            if self.column[v] < 0:
                continue
            rows = slice(self.column[v] * b, self.column[v] * b + b)
            Jp = J[:, p * b : p * b + b]
            self.g[rows] += Jp.T @ W @ r
            for q, u in enumerate((self.graph.i[k], self.graph.j[k])):
                if self.column[u] >= 0:
                    cols = slice(self.column[u] * b, self.column[u] * b + b)
                    self.H[rows, cols] += Jp.T @ W @ J[:, q * b : q * b + b]

    def step(self) -> np.ndarray:
        return -np.linalg.solve(self.H, self.g)


def _laplacian_solve(graph: PoseGraph, free: np.ndarray, w: np.ndarray, c: np.ndarray,
                     x: np.ndarray) -> np.ndarray:
    """``min Σ w‖x_j − x_i − c‖²`` over the free poses, the others at ``x`` (13)/(21)."""
    dense = _Dense(graph, free, 1)
    for k in range(graph.m):
        i, j = graph.i[k], graph.j[k]
        known = (0.0 if free[j] else x[j]) - (0.0 if free[i] else x[i])
        dense.add(k, np.array([[-1.0, 1.0]]), np.array([[w[k]]]), (c[k] - known)[None, :])
    out = np.array(x, dtype=np.float64, copy=True)
    out[free] = -dense.step()
    return out


def _chordal(graph: PoseGraph, R_fixed: np.ndarray, free: np.ndarray) -> np.ndarray:
    d = graph.dimension
    X_fixed = np.where(free[:, None, None], 0.0, np.swapaxes(R_fixed, 1, 2))
    dense = _Dense(graph, free, d)
    for k in range(graph.m):
        i, j = graph.i[k], graph.j[k]
        J = np.hstack([-graph.R[k].T, np.eye(d)])
        dense.add(k, J, graph.kappa[k] * np.eye(d), X_fixed[j] - graph.R[k].T @ X_fixed[i])
    R = np.array(R_fixed, dtype=np.float64, copy=True)
    R[free] = project(np.swapaxes(dense.step().reshape(-1, d, d), 1, 2))
    return R


def _positions(graph: PoseGraph, R: np.ndarray, t: np.ndarray, free: np.ndarray) -> np.ndarray:
    D = np.array([R[graph.i[k]] @ graph.t[k] for k in range(graph.m)])
    return _laplacian_solve(graph, free, graph.tau, D, t)


def _rs(graph: PoseGraph, R: np.ndarray, free: np.ndarray) -> tuple[np.ndarray, int]:
    r = rotation_dim(graph.dimension)
    for iteration in range(1, MAX_ITERATIONS + 1):
        B = np.array([s_vector(R[graph.i[k]] @ graph.R[k] @ R[graph.j[k]].T) for k in range(graph.m)])
        delta = _laplacian_solve(graph, free, graph.kappa, B, np.zeros((graph.n, r)))
        R = retract(R, delta)
        if np.max(np.linalg.norm(delta, axis=1)) <= DELTA_THRESHOLD:
            return R, iteration
    return R, MAX_ITERATIONS


def _ps_step(graph: PoseGraph, t: np.ndarray, R: np.ndarray, free: np.ndarray, lever: str) -> np.ndarray:
    """(53)/(56): J_k, W_k and r_k of ``swarmpose.pgo.linearise``'s docstring, edge by edge."""
    d, r = graph.dimension, rotation_dim(graph.dimension)
    b = d + r
    dense = _Dense(graph, free, b)
    for k in range(graph.m):
        i, j = graph.i[k], graph.j[k]
        arm = t[j] - t[i] if lever == LEVER_ESTIMATE else R[i] @ graph.t[k]
        J = np.zeros((b, 2 * b))
        J[:d, :d], J[:d, d:b], J[:d, b : b + d] = -np.eye(d), cross(arm), np.eye(d)
        J[d:, d:b], J[d:, b + d :] = -np.eye(r), np.eye(r)
        W = np.diag(np.r_[np.full(d, graph.tau[k]), np.full(r, 2.0 * graph.kappa[k])])
        residual = np.r_[t[j] - t[i] - R[i] @ graph.t[k], -s_vector(R[i] @ graph.R[k] @ R[j].T)]
        dense.add(k, J, W, residual[:, None])
    step = np.zeros((graph.n, b))
    step[free] = dense.step().reshape(-1, b)
    return step


def _ps(graph: PoseGraph, t: np.ndarray, R: np.ndarray, free: np.ndarray,
        lever: str) -> tuple[np.ndarray, np.ndarray, int]:
    """Algorithm 2 with the stopping rules of §VIII and the halving of ``swarmpose.pgo.ps``."""
    d = graph.dimension
    cost = loop_cost(graph, t, R)
    iterations = 0
    while iterations < MAX_ITERATIONS:
        step = _ps_step(graph, t, R, free, lever)
        for _ in range(MAX_HALVINGS + 1):
            t_new, R_new = t + step[:, :d], retract(R, step[:, d:])
            new_cost = loop_cost(graph, t_new, R_new)
            if new_cost <= cost:
                break
            step = step * 0.5
        else:
            break
        iterations += 1
        t, R, change, cost = t_new, R_new, (cost - new_cost) / new_cost, new_cost
        if np.max(np.linalg.norm(step[:, d:], axis=1)) <= DELTA_THRESHOLD or change <= COST_THRESHOLD:
            break
    return _positions(graph, R, t, free), R, iterations


def _reference(graph: PoseGraph, method: str, lever: str) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    anchor = anchor_of(graph)
    free = anchor.free
    iterations = {"rs": 0, "ps": 0}
    R = _chordal(graph, anchor.R, free)
    if method == "rs+ps":
        R, iterations["rs"] = _rs(graph, R, free)
    t = _positions(graph, R, anchor.t, free)
    t, R, iterations["ps"] = _ps(graph, t, R, free, lever)
    return t, R, iterations


def _graph(seed: int, d: int, fixed: tuple[int, ...]) -> PoseGraph:
    graph, _, _ = random_graph(np.random.default_rng(seed), n=24, loops=30, d=d, rot_std=0.15, trans_std=0.3)
    return replace(graph, fixed=fixed)


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize(("method", "lever", "fixed"), [
    ("rs+ps", LEVER_ESTIMATE, ()), ("rs+ps", LEVER_ESTIMATE, (0, 5, 17)), ("ps", LEVER_MEASUREMENT, (3,)),
])
def test_pipeline_equals_the_dense_reference(seed: int, d: int, method: str, lever: str,
                                             fixed: tuple[int, ...]) -> None:
    """``method`` ``ps`` here starts from chordal, the reference's start for both."""
    graph = _graph(100 * d + seed, d, fixed)
    t_ref, R_ref, iterations = _reference(graph, method, lever)
    solution = solve(graph, method, lever=lever)
    cost_ref = loop_cost(graph, t_ref, R_ref)
    assert solution.cost.total == pytest.approx(cost_ref, rel=RELATIVE)
    assert solution.iterations == iterations
    scale = np.abs(t_ref).max()
    assert np.abs(solution.t - t_ref).max() <= RELATIVE * scale
    assert np.abs(solution.R - R_ref).max() <= RELATIVE
    assert graph.initial_t is not None  # random_graph's truth, the anchored poses' values
    assert np.array_equal(solution.t[list(fixed)], graph.initial_t[list(fixed)])


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("lever", [LEVER_ESTIMATE, LEVER_MEASUREMENT])
def test_closed_form_normal_equations_equal_the_linearisation(d: int, lever: str) -> None:
    """:class:`IsotropicSystem` (no J, no W) against ``BlockSystem.assemble(linearise(…))``, the
    general form, away from the optimum and with several poses fixed."""
    rng = np.random.default_rng(30 + d)
    graph, t, R = random_graph(rng, n=20, loops=25, d=d, rot_std=0.3, trans_std=0.5)
    t = t + rng.normal(0.0, 0.5, size=t.shape)
    free = np.ones(graph.n, dtype=bool)
    free[[0, 4, 11]] = False
    system = BlockSystem(graph.n, graph.i, graph.j, free, d + rotation_dim(d))
    H_ref, g_ref = system.assemble(linearise(graph, t, R, ISOTROPIC, lever))
    model = IsotropicSystem(graph, system, lever)
    at = model.evaluate(t, R)
    H, g = model.normal_equations(at)
    assert at.cost == pytest.approx(loop_cost(graph, t, R), rel=1e-12)
    H_dense, H_ref_dense = system.blocks_csr(H).toarray(), H_ref.toarray()
    assert np.abs(H_dense - H_ref_dense).max() <= 1e-12 * np.abs(H_ref_dense).max()
    assert np.abs(g - g_ref).max() <= 1e-12 * np.abs(g_ref).max()
