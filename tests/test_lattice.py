"""The lattice graphs of ``swarmpose bench solve``: shapes, numbering and measurements against
closed forms and the true poses, and RS+PS recovering a noise-free lattice exactly."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmpose.errors import SwarmposeError
from swarmpose.geometry import pose
from swarmpose.pgo.cost import sesync_cost
from swarmpose.pgo.pipeline import solve
from swarmpose.tools.scenarios.lattice import boustrophedon, lattice, lattice_edges, lattice_shape


@pytest.mark.parametrize(("n", "d", "shape"), [
    (100, 2, (10, 10)), (250, 2, (10, 25)), (500, 2, (20, 25)), (1000, 2, (25, 40)), (7, 2, (1, 7)),
    (100, 3, (4, 5, 5)), (125, 3, (5, 5, 5)), (250, 3, (5, 5, 10)), (500, 3, (5, 10, 10)), (1000, 3, (10, 10, 10)),
])
def test_shape_is_the_most_nearly_square_factorisation(n: int, d: int, shape: tuple[int, ...]) -> None:
    assert lattice_shape(n, d) == shape
    divisors = [a for a in range(1, n + 1) if n % a == 0]
    brute = [s for s in itertools.product(divisors, repeat=d) if np.prod(s) == n and list(s) == sorted(s)]
    assert min(s[-1] / s[0] for s in brute) == shape[-1] / shape[0]


def test_bad_sizes_are_one_line_errors() -> None:
    with pytest.raises(SwarmposeError, match="n ≥ 2"):
        lattice_shape(1, 2)
    with pytest.raises(SwarmposeError, match="2 or 3 dimensions"):
        lattice_shape(10, 4)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(1, 6), min_size=1, max_size=3))
def test_path_and_edges_of_any_shape(sides: list[int]) -> None:
    shape = tuple(sides)
    ids = boustrophedon(shape)
    n = int(np.prod(shape))
    assert sorted(ids.ravel().tolist()) == list(range(n))
    coordinates, edges = lattice_edges(shape)
    # consecutive ids are lattice neighbours (L1 distance 1)
    assert np.all(np.abs(np.diff(coordinates, axis=0)).sum(axis=1) == 1)
    # every neighbour pair once: Σ_axis (n / side)(side − 1) edges, each at L1 distance 1, i < j
    assert len(edges) == sum(n // s * (s - 1) for s in shape)
    assert np.all(np.abs(coordinates[edges[:, 1]] - coordinates[edges[:, 0]]).sum(axis=1) == 1)
    assert np.all(edges[:, 0] < edges[:, 1])
    assert len({tuple(e) for e in edges.tolist()}) == len(edges)


@pytest.mark.parametrize("d", [2, 3])
def test_noise_free_lattice_is_measured_exactly_and_solved_exactly(d: int) -> None:
    graph, t, R = lattice(60, d, seed=3, noise_t=0.0, noise_r_deg=0.0)
    rel_t, rel_R = pose.relative(t[graph.i], R[graph.i], t[graph.j], R[graph.j])
    assert np.abs(graph.t - rel_t).max() < 1e-12 and np.abs(graph.R - rel_R).max() < 1e-12
    assert sesync_cost(graph, t, R).total < 1e-20
    solution = solve(graph)
    assert solution.cost.total < 1e-18
    # the anchor (pose 0) is held at the identity: the solution is the truth moved by T_0⁻¹
    expected_t, expected_R = pose.relative(np.repeat(t[:1], graph.n, 0), np.repeat(R[:1], graph.n, 0), t, R)
    assert np.abs(solution.R - expected_R).max() < 1e-9 and np.abs(solution.t - expected_t).max() < 1e-9


def test_noise_sets_the_weights() -> None:
    graph, _, _ = lattice(100, 3, noise_t=0.1, noise_r_deg=1.0)
    assert graph.m == 235
    assert np.allclose(graph.tau, 100.0) and np.allclose(graph.kappa, 1.0 / (2.0 * np.radians(1.0) ** 2))
