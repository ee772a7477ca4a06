"""The structural parameter ā: the complete-graph closed form (50), selected inversion against
the dense inverse, and (46) against its dense definition."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from swarmpose.pgo.linalg import inverse_diagonal
from swarmpose.pgo.structure import complete_graph_abar, structural_parameter
from swarmpose.problem.graph import PoseGraph, incidence, laplacian
from tests.test_pgo_cost import random_graph


def _graph(n: int, i: np.ndarray, j: np.ndarray) -> PoseGraph:
    m = i.size
    return PoseGraph(3, n, i, j, np.zeros((m, 3)), np.broadcast_to(np.eye(3), (m, 3, 3)).copy(), np.ones(m), np.ones(m))


@pytest.mark.parametrize("vertices", [2, 3, 10, 41])
def test_complete_graph_matches_closed_form_50(vertices: int) -> None:
    i, j = np.triu_indices(vertices, 1)
    structure = structural_parameter(_graph(vertices, i, j))
    assert structure.abar == pytest.approx(complete_graph_abar(vertices), rel=1e-12)
    assert structure.abar == pytest.approx(np.sqrt(2.0 / vertices), rel=1e-12)
    # (46) with equal weights is (47): A‡ does not depend on a common scale of Ω.
    weighted = structural_parameter(_graph(vertices, i, j), np.full(i.size, 3.7))
    assert weighted.abar == pytest.approx(structure.abar, rel=1e-12)


def test_selected_inversion_matches_the_dense_inverse() -> None:
    rng = np.random.default_rng(0)
    side = 12
    index = np.arange(side * side).reshape(side, side)
    i = np.concatenate([index[:, :-1].ravel(), index[:-1, :].ravel(), rng.integers(0, side * side, 20)])
    j = np.concatenate([index[:, 1:].ravel(), index[1:, :].ravel(), rng.integers(0, side * side, 20)])
    keep = i != j
    L = laplacian(side * side, i[keep], j[keep], rng.uniform(0.5, 2.0, keep.sum()))[1:, 1:]
    expected = np.diag(np.linalg.inv(L.toarray()))
    assert np.allclose(inverse_diagonal(L), expected, rtol=1e-11)
    A = sp.random(60, 60, density=0.05, random_state=1)
    M = (A @ A.T + sp.eye(60)).tocsr()
    assert np.allclose(inverse_diagonal(M), np.diag(np.linalg.inv(M.toarray())), rtol=1e-11)


def test_weighted_structure_matches_its_definition_46() -> None:
    graph, _, _ = random_graph(np.random.default_rng(4), n=20, loops=25)
    A = incidence(graph.n, graph.i, graph.j, anchor=0).toarray()
    W = np.diag(graph.kappa)
    pinv = np.linalg.solve(A.T @ W @ A, A.T @ W)  # A‡ of (22)
    diagonal = np.diag(pinv @ pinv.T)
    structure = structural_parameter(graph, graph.kappa)
    assert structure.abar == pytest.approx(np.sqrt(diagonal.max()), rel=1e-11)
    assert structure.vertex == int(np.argmax(diagonal)) + 1
    equal = structural_parameter(graph)
    L_inv = np.linalg.inv(A.T @ A)
    assert equal.abar == pytest.approx(np.sqrt(np.diag(L_inv).max()), rel=1e-11)
