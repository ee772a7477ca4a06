"""Measurement graphs: Laplacian, incidence, neighbours, connectivity, spectra."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given
from hypothesis import strategies as st

from swarmpose.errors import DisconnectedGraphError
from swarmpose.problem import graph as G
from swarmpose.problem.graph import PoseGraph

# Directed measurements with repeats: 0→1 twice and 1→0 once (three measurements of one pair).
FROM = np.array([0, 0, 1, 1, 2, 3, 0, 2])
TO = np.array([1, 1, 0, 2, 3, 4, 4, 0])
N = 5


def dense_laplacian(n, i, j, w=None):
    """Hand computation: every measurement k adds w_k to both degrees and −w_k off-diagonal."""
    w = np.ones(len(i)) if w is None else w
    L = np.zeros((n, n))
    for a, b, wk in zip(i, j, w, strict=True):
        L[a, a] += wk
        L[b, b] += wk
        L[a, b] -= wk
        L[b, a] -= wk
    return L


def make_graph(n=N, i=FROM, j=TO):
    m = len(i)
    return PoseGraph(dimension=3, n=n, i=np.asarray(i), j=np.asarray(j), t=np.zeros((m, 3)),
                     R=np.broadcast_to(np.eye(3), (m, 3, 3)).copy(), kappa=np.ones(m), tau=np.ones(m))


def test_laplacian_counts_every_measurement():
    L = make_graph().laplacian()
    assert sp.issparse(L)
    assert np.array_equal(L.toarray(), dense_laplacian(N, FROM, TO))
    assert L.toarray()[0, 1] == -3.0  # three measurements of the pair {0, 1}
    assert L.toarray()[0, 0] == 5.0  # 0→1, 0→1, 1→0, 0→4, 2→0
    assert np.allclose(L.toarray().sum(axis=1), 0)


def test_weighted_laplacian_counts_every_measurement():
    w = np.linspace(0.5, 4.0, len(FROM))
    L = G.laplacian(N, FROM, TO, w)
    assert np.allclose(L.toarray(), dense_laplacian(N, FROM, TO, w), atol=1e-15)
    assert np.allclose(L.toarray(), L.toarray().T)


def test_incidence_matrix_rows_and_reduced_gram_is_reduced_laplacian():
    g = make_graph()
    full = g.incidence(anchor=None)
    assert full.shape == (len(FROM), N)
    dense = full.toarray()
    for k, (a, b) in enumerate(zip(FROM, TO, strict=True)):
        expected = np.zeros(N)
        expected[a], expected[b] = -1.0, 1.0
        assert np.array_equal(dense[k], expected)
    assert np.array_equal((full.T @ full).toarray(), dense_laplacian(N, FROM, TO))
    for anchor in (0, 3):
        A = g.incidence(anchor=anchor)
        assert sp.issparse(A) and A.shape == (len(FROM), N - 1)
        keep = [v for v in range(N) if v != anchor]
        reduced = dense_laplacian(N, FROM, TO)[np.ix_(keep, keep)]
        assert np.array_equal((A.T @ A).toarray(), reduced)
        w = np.arange(1.0, len(FROM) + 1.0)
        reduced_w = dense_laplacian(N, FROM, TO, w)[np.ix_(keep, keep)]
        assert np.allclose((A.T @ sp.diags(w) @ A).toarray(), reduced_w)
    # the reduced Laplacian of a connected graph is positive definite
    assert np.linalg.eigvalsh((g.incidence().T @ g.incidence()).toarray()).min() > 0


def test_neighbours_are_distinct_sorted_and_undirected():
    nb = make_graph().neighbours()
    assert [x.tolist() for x in nb] == [[1, 2, 4], [0, 2], [0, 1, 3], [2, 4], [0, 3]]


def test_adjacency_adds_repeated_weights():
    A = G.adjacency(N, FROM, TO).toarray()
    assert A[0, 1] == A[1, 0] == 3.0
    assert np.array_equal(A, A.T)


def test_connected_graph_passes_and_single_vertex_is_connected():
    make_graph().check_connected()
    G.check_connected(1, np.zeros(0, dtype=int), np.zeros(0, dtype=int))
    assert make_graph().components() == [[0, 1, 2, 3, 4]]


def test_disconnected_graph_error_names_the_components():
    i = np.array([0, 1, 3])
    j = np.array([1, 2, 4])
    with pytest.raises(DisconnectedGraphError) as info:
        G.check_connected(6, i, j, source="field.g2o")
    assert str(info.value) == "field.g2o: measurement graph is disconnected: 3 components ({0, 1, 2}; {3, 4}; {5})"
    assert info.value.components == [[0, 1, 2], [3, 4], [5]]
    with pytest.raises(DisconnectedGraphError, match=r"^measurement graph is disconnected: 3 components "
                       r"\(\{0, 1, 2, 3, 4\}; \{5\}; \{6\}\)$"):
        make_graph(n=7).check_connected()  # two isolated vertices


@given(st.integers(1, 12).flatmap(lambda n: st.tuples(
    st.just(n), st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=20))))
def test_check_connected_agrees_with_the_components(case: tuple[int, list[tuple[int, int]]]) -> None:
    """The directed, weakly connected count of check_connected against the undirected components,
    for any direction, repeat and self-loop of the measurements."""
    n, edges = case
    i = np.array([a for a, _ in edges], dtype=np.int64)
    j = np.array([b for _, b in edges], dtype=np.int64)
    if len(G.components(n, i, j)) == 1:
        G.check_connected(n, i, j)
    else:
        with pytest.raises(DisconnectedGraphError):
            G.check_connected(n, i, j)


def test_disconnected_error_abbreviates_big_and_many_components():
    # one component 0..9 (a path), then singletons 10..15: 7 components in all
    i = np.arange(9)
    j = np.arange(1, 10)
    with pytest.raises(DisconnectedGraphError) as info:
        G.check_connected(16, i, j)
    msg = str(info.value)
    assert msg == (
        "measurement graph is disconnected: 7 components "
        "({0, 1, ..., 9} (10 vertices); {10}; {11}; {12}; {13}; and 2 more)"
    )


def test_degree_stats():
    L = make_graph().laplacian()
    assert G.degree_stats(L) == {"min": 2.0, "median": 3.0, "max": 5.0}


def ring(n):
    k = np.arange(n)
    return k, (k + 1) % n


def test_laplacian_extremes_of_a_ring():
    i, j = ring(5)
    lam2, lam_max = G.laplacian_extremes(G.laplacian(5, i, j))
    assert lam2 == pytest.approx(2 - 2 * math.cos(2 * math.pi / 5), abs=1e-12)
    assert lam_max == pytest.approx(2 - 2 * math.cos(4 * math.pi / 5), abs=1e-12)


@pytest.fixture
def eigsh_calls(monkeypatch):
    """Count the calls to the sparse eigensolver (swarmpose.problem.graph imports it when first needed)."""
    import scipy.sparse.linalg as spla

    calls = []
    real = spla.eigsh

    def spy(*args, **kwargs):
        calls.append(kwargs.get("sigma"))
        return real(*args, **kwargs)

    monkeypatch.setattr(spla, "eigsh", spy)
    return calls


def test_laplacian_extremes_sparse_path_on_a_grid(eigsh_calls):
    # 25 × 20 lattice (500 vertices > DENSE_SPECTRUM_MAX): the spectrum of P_w □ P_h is
    # {2 − 2cos(πa/w) + 2 − 2cos(πb/h)}, so λ2 = 2 − 2cos(π/25), λmax = (2 − 2cos(24π/25)) + (2 − 2cos(19π/20)).
    w, h = 25, 20
    idx = np.arange(w * h).reshape(h, w)
    i = np.concatenate([idx[:, :-1].ravel(), idx[:-1, :].ravel()])
    j = np.concatenate([idx[:, 1:].ravel(), idx[1:, :].ravel()])
    L = G.laplacian(w * h, i, j)
    assert L.shape[0] > G.DENSE_SPECTRUM_MAX
    lam2, lam_max = G.laplacian_extremes(L)
    assert len(eigsh_calls) == 2
    assert lam2 == pytest.approx(2 - 2 * math.cos(math.pi / w), rel=1e-8)
    assert lam_max == pytest.approx(4 - 2 * math.cos(24 * math.pi / w) - 2 * math.cos(19 * math.pi / h), rel=1e-8)


def test_laplacian_extremes_sparse_path_matches_eigvalsh(eigsh_calls):
    # A 450-vertex weighted multigraph: a spanning path plus random extra (repeated) edges.
    rng = np.random.default_rng(8)
    n = 450
    extra_i = rng.integers(0, n, 900)
    extra_j = rng.integers(0, n, 900)
    keep = extra_i != extra_j
    i = np.concatenate([np.arange(n - 1), extra_i[keep], [3, 3]])
    j = np.concatenate([np.arange(1, n), extra_j[keep], [4, 4]])
    w = rng.uniform(0.1, 10.0, len(i))
    L = G.laplacian(n, i, j, w)
    ev = np.linalg.eigvalsh(L.toarray())
    lam2, lam_max = G.laplacian_extremes(L)
    assert len(eigsh_calls) == 2
    assert lam2 == pytest.approx(ev[1], rel=1e-8)
    assert lam_max == pytest.approx(ev[-1], rel=1e-8)


def test_laplacian_extremes_dense_path_matches_eigvalsh(eigsh_calls):
    rng = np.random.default_rng(9)
    n = 60
    i = np.concatenate([np.arange(n - 1), rng.integers(0, n // 2, 40)])
    j = np.concatenate([np.arange(1, n), rng.integers(n // 2, n, 40)])
    L = G.laplacian(n, i, j)
    ev = np.linalg.eigvalsh(L.toarray())
    assert G.laplacian_extremes(L) == pytest.approx((ev[1], ev[-1]), rel=1e-12)
    assert eigsh_calls == []
    assert G.laplacian_extremes(sp.csr_matrix((1, 1))) == (0.0, 0.0)
