"""The objectives f and F against straightforward per-edge loops, and the dataset VERTEX costs.

``loop_cost``/``loop_full_cost`` and ``random_graph`` are reused by the other PGO tests.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from swarmpose.geometry import so2, so3
from swarmpose.pgo.cost import full_cost, sesync_cost
from swarmpose.problem.graph import PoseGraph
from swarmpose.tools.formats.g2o import read_g2o


def loop_cost(graph: PoseGraph, t: np.ndarray, R: np.ndarray) -> float:
    """f = Σ κ‖R_j − R_i R̃‖²_F + τ‖t_j − t_i − R_i t̃‖², one edge at a time."""
    total = 0.0
    for k in range(graph.m):
        i, j = int(graph.i[k]), int(graph.j[k])
        rot = R[j] - R[i] @ graph.R[k]
        tr = t[j] - t[i] - R[i] @ graph.t[k]
        total += graph.kappa[k] * float(np.sum(rot * rot)) + graph.tau[k] * float(tr @ tr)
    return total


def loop_full_cost(graph: PoseGraph, t: np.ndarray, R: np.ndarray) -> float:
    """F = Σ eᵀ I e with g2o-like errors in the measurement frame, one edge at a time."""
    assert graph.information is not None, "F needs the information matrices"
    total = 0.0
    for k in range(graph.m):
        i, j = int(graph.i[k]), int(graph.j[k])
        Z, z = graph.R[k], graph.t[k]
        e_t = Z.T @ (R[i].T @ (t[j] - t[i]) - z)
        E = Z.T @ R[i].T @ R[j]
        if graph.dimension == 3:
            e_r = 0.25 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
        else:
            e_r = np.array([np.sin(np.arctan2(E[1, 0], E[0, 0]))])
        e = np.concatenate([e_t, e_r])
        total += float(e @ graph.information[k] @ e)
    return total


def random_graph(rng: np.random.Generator, n: int = 25, loops: int = 30, d: int = 3,
                 rot_std: float = 0.02, trans_std: float = 0.05) -> tuple[PoseGraph, np.ndarray, np.ndarray]:
    """A connected graph (chain + random loop closures) with noisy measurements of random truth
    poses, random positive weights and random positive-definite information; returns
    ``(graph, t_true, R_true)`` with the truth also as the VERTEX guess."""
    if d == 3:
        R_true = so3.random_rotations(rng, n)
        noise = lambda m: so3.isotropic_noise(rng, rot_std, m)  # noqa: E731
    else:
        R_true = so2.random_rotations(rng, n)
        noise = lambda m: so2.isotropic_noise(rng, rot_std, m)  # noqa: E731
    t_true = rng.normal(0.0, 3.0, size=(n, d))
    extra_i = rng.integers(0, n, size=loops)
    extra_j = (extra_i + rng.integers(2, n - 1, size=loops)) % n
    i = np.concatenate([np.arange(n - 1), extra_i])
    j = np.concatenate([np.arange(1, n), extra_j])
    m = i.size
    R_meas = np.swapaxes(R_true[i], 1, 2) @ R_true[j] @ noise(m)
    t_meas = np.einsum("kba,kb->ka", R_true[i], t_true[j] - t_true[i]) + rng.normal(0.0, trans_std, size=(m, d))
    b = d + d * (d - 1) // 2
    A = rng.normal(size=(m, b, b))
    information = A @ np.swapaxes(A, 1, 2) + b * np.eye(b)
    graph = PoseGraph(
        dimension=d, n=n, i=i, j=j, t=t_meas, R=R_meas,
        kappa=rng.uniform(0.5, 5.0, m), tau=rng.uniform(0.5, 5.0, m),
        information=information, initial_t=t_true.copy(), initial_R=R_true.copy(),
    )
    return graph, t_true, R_true


@pytest.mark.parametrize("d", [2, 3])
def test_costs_match_per_edge_loops(d: int) -> None:
    rng = np.random.default_rng(d)
    graph, _, _ = random_graph(rng, d=d, rot_std=0.3, trans_std=0.5)
    t = rng.normal(size=(graph.n, d))
    R = so3.random_rotations(rng, graph.n) if d == 3 else so2.random_rotations(rng, graph.n)
    f = sesync_cost(graph, t, R)
    assert f.total == pytest.approx(loop_cost(graph, t, R), rel=1e-12)
    assert f.total == pytest.approx(f.rotation + f.translation, rel=1e-15)
    F = full_cost(graph, t, R)
    assert F.total == pytest.approx(loop_full_cost(graph, t, R), rel=1e-12)
    assert F.total == pytest.approx(F.rotation + F.translation + F.cross, rel=1e-12)


@pytest.mark.datasets
@pytest.mark.parametrize(
    ("name", "expected"),
    [("parking-garage.g2o", 16723.84), ("sphere2500.g2o", 2577260.05), ("torus3D.g2o", 3772248.04)],
)
def test_vertex_guess_costs_of_the_datasets(dataset: Callable[[str], Path], name: str, expected: float) -> None:
    graph = read_g2o(dataset(name))
    assert graph.initial_t is not None and graph.initial_R is not None  # the datasets have VERTEX lines
    f = sesync_cost(graph, graph.initial_t, graph.initial_R).total
    assert f == pytest.approx(expected, abs=0.01)
    if name == "parking-garage.g2o":
        assert f == pytest.approx(loop_cost(graph, graph.initial_t, graph.initial_R), rel=1e-9)
