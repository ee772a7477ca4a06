"""The per-agent update law (swarmpose.consensus.law): processing, fusion, the laws and their vectorised form."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmpose.consensus.consistency import BROKEN_EDGE_FACTOR, fuse, pairwise_rotations
from swarmpose.consensus.law import Bundle, build_local, locals_from_graph, stack, step, step_size, velocities
from swarmpose.errors import SwarmposeError
from swarmpose.geometry import so3
from swarmpose.problem.graph import laplacian, laplacian_extremes
from swarmpose.tools.scenarios.generators import paper_ring, random_geometric
from tests.runtime_helpers import accepted

seeds = st.integers(min_value=0, max_value=10_000)


def _random_state(rng: np.random.Generator, n: int, d: int) -> tuple[np.ndarray, np.ndarray]:
    t = rng.normal(size=(n, d))
    x = rng.normal(size=(n, 3 if d == 3 else 1))
    if d == 3:
        x *= (rng.uniform(0, 3.0, n) / np.linalg.norm(x, axis=1))[:, None]
    return t, x


@pytest.mark.parametrize("mode", ["translation", "rotation", "pose"])
@pytest.mark.parametrize("law", ["21", "3a"])
@pytest.mark.parametrize("dimension", [3, 2])
def test_vectorised_law_equals_per_agent_law(mode: str, law: str, dimension: int) -> None:
    sc = random_geometric(30, seed=3, dimension=dimension)
    locs = locals_from_graph(sc.measurements, "broken-edge")
    S = stack(locs)
    t, x = _random_state(np.random.default_rng(1), sc.n, dimension)
    tv, xv = S.step(t, x, 0.03, mode, law)
    for loc in locs:
        i, nb = loc.agent, loc.neighbours
        ti, xi = step(loc, t[i], x[i], t[nb], x[nb], 0.03, mode, law)
        np.testing.assert_allclose(ti, tv[i], rtol=0, atol=1e-12)
        np.testing.assert_allclose(xi, xv[i], rtol=0, atol=1e-12)


def test_rotation_velocity_is_interaction_matrix_times_omega() -> None:
    sc = paper_ring(5, seed=2)
    loc = locals_from_graph(sc.measurements)[0]
    t, x = _random_state(np.random.default_rng(0), 5, 3)
    nb = loc.neighbours
    omega = (x[nb] - x[0] - loc.x_offset).sum(axis=0)
    _, x_dot = velocities(loc, t[0], x[0], t[nb], x[nb], "rotation")
    np.testing.assert_allclose(x_dot, so3.interaction_matrix(x[0]) @ omega, atol=1e-14)
    R0 = so3.exp(x[0])
    nu = (t[nb] - t[0] - loc.t_offset @ R0.T).sum(axis=0)
    t_dot, _ = velocities(loc, t[0], x[0], t[nb], x[nb], "translation", "3a")
    np.testing.assert_allclose(t_dot, nu, atol=1e-14)


def test_laws_21_and_3a_agree_in_translation_mode() -> None:
    """With the true relative rotations in (20), (3a) and (21) give the same offsets."""
    sc = paper_ring(5, seed=4)
    assert sc.truth_R is not None
    S = stack(locals_from_graph(sc.measurements, "pairwise", sc.truth_R))
    x = so3.log(sc.truth_R)
    np.testing.assert_allclose(S.translation_offsets(x, "21"), S.translation_offsets(x, "3a"), atol=1e-13)


@settings(max_examples=25, deadline=None)
@given(seeds, seeds)
def test_law_21_offsets_cancel_for_any_rotation_estimates(scene_seed: int, state_seed: int) -> None:
    sc = paper_ring(6, seed=scene_seed)
    S = stack(locals_from_graph(sc.measurements, "pairwise"))
    _, x = _random_state(np.random.default_rng(state_seed), 6, 3)
    delta = S.translation_offsets(x, "21")
    assert np.linalg.norm(delta.sum(axis=0)) < 1e-12


def test_velocities_vanish_at_the_truth_without_noise() -> None:
    sc = paper_ring(5, seed=5, noise_t=0.0, noise_r_deg=0.0, dimension=2, spread_deg=40)
    S = stack(locals_from_graph(sc.measurements))
    assert sc.truth_t is not None and sc.truth_R is not None
    x = np.array([np.arctan2(R[1, 0], R[0, 0]) for R in sc.truth_R])[:, None]
    t_dot, x_dot = S.velocities(sc.truth_t, x, "pose")
    assert np.abs(t_dot).max() < 1e-14 and np.abs(x_dot).max() < 1e-14


@settings(max_examples=30, deadline=None)
@given(seeds)
def test_fusion_of_two_rotations_is_the_geodesic_midpoint(seed: int) -> None:
    rng = np.random.default_rng(seed)
    R1 = so3.random_rotations(rng)
    R2 = R1 @ so3.exp(rng.normal(size=3) * 0.5)
    t = rng.normal(size=(2, 3))
    tf, Rf, kappa, tau = fuse(
        np.zeros(2, dtype=np.int64), t, np.stack([R1, R2]), np.array([2.0, 2.0]), np.array([1.0, 3.0])
    )
    midpoint = R1 @ so3.exp(0.5 * so3.log(R1.T @ R2))
    np.testing.assert_allclose(Rf[0], midpoint, atol=1e-12)
    np.testing.assert_allclose(tf[0], (t[0] + 3 * t[1]) / 4, atol=1e-15)
    assert kappa[0] == 4.0 and tau[0] == 4.0


def test_repeated_identical_measurements_fuse_to_the_single_one() -> None:
    sc = paper_ring(5, seed=6)
    g = sc.measurements
    single = locals_from_graph(g)
    twice = {}
    for v in range(5):
        rows = np.flatnonzero(g.i == v)
        twice[v] = Bundle(to=np.repeat(g.j[rows], 3), t=np.repeat(g.t[rows], 3, axis=0),
                          R=np.repeat(g.R[rows], 3, axis=0))
    for v in range(5):
        nbrs = np.unique(twice[v].to).tolist()
        loc = build_local(v, twice[v], {j: twice[j] for j in nbrs})
        np.testing.assert_allclose(loc.x_offset, single[v].x_offset, atol=1e-12)
        np.testing.assert_allclose(loc.t_offset, single[v].t_offset, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(seeds)
def test_pairwise_processing_is_pairwise_consistent(seed: int) -> None:
    """(19): R'_ij R'_ji = I; (20): t'_ij = −R'_ij t'_ji (corrected Definition 3); x'_ji = −x'_ij exactly."""
    sc = paper_ring(5, seed=seed, noise_r_deg=10.0)
    locs = locals_from_graph(sc.measurements)
    for i in range(5):
        for row, j in enumerate(locs[i].neighbours.tolist()):
            back = int(np.flatnonzero(locs[j].neighbours == i)[0])
            assert np.array_equal(locs[j].x_offset[back], -locs[i].x_offset[row])
            Rij = so3.exp(locs[i].x_offset[row])
            Rji = so3.exp(locs[j].x_offset[back])
            np.testing.assert_allclose(Rij @ Rji, np.eye(3), atol=1e-12)
            np.testing.assert_allclose(locs[i].t_offset[row], -Rij @ locs[j].t_offset[back], atol=1e-12)
    mine = sc.measurements.R[0]
    rev = sc.measurements.R[np.flatnonzero((sc.measurements.i == sc.measurements.j[0]) & (sc.measurements.j == 0))[0]]
    np.testing.assert_allclose(pairwise_rotations(mine, rev) @ pairwise_rotations(rev, mine), np.eye(3), atol=1e-12)


def test_broken_edge_scales_only_agent_0s_measurement_of_its_first_neighbour() -> None:
    sc = paper_ring(5, seed=7)
    good = locals_from_graph(sc.measurements, "pairwise")
    bad = locals_from_graph(sc.measurements, "broken-edge")
    np.testing.assert_array_equal(bad[0].x_offset[0], BROKEN_EDGE_FACTOR * good[0].x_offset[0])
    np.testing.assert_array_equal(bad[0].t_offset[0], BROKEN_EDGE_FACTOR * good[0].t_offset[0])
    np.testing.assert_array_equal(bad[0].t_mine[0], BROKEN_EDGE_FACTOR * good[0].t_mine[0])
    np.testing.assert_array_equal(bad[0].x_offset[1:], good[0].x_offset[1:])
    for v in range(1, 5):
        np.testing.assert_array_equal(bad[v].x_offset, good[v].x_offset)
        np.testing.assert_array_equal(bad[v].t_mine, good[v].t_mine)
        np.testing.assert_array_equal(bad[v].t_theirs, good[v].t_theirs)
    assert good[0].neighbours[0] == 1


@pytest.mark.parametrize("agents,seed", [(20, 0), (60, 1), (200, 2)])
def test_step_size_rule_is_within_the_synchronous_bound(agents: int, seed: int) -> None:
    sc = random_geometric(agents, seed=seed)
    S = stack(locals_from_graph(sc.measurements))
    eps = step_size(int(S.degrees.max()))
    _, lam_max = laplacian_extremes(laplacian(agents, S.edges[:, 0], S.edges[:, 1]))
    assert eps * lam_max <= 1.0 < 2.0
    assert np.all(1.0 - eps * S.degrees >= 0.5)


def test_bad_input_raises_one_line_errors() -> None:
    sc = paper_ring(5, seed=0)
    g = sc.measurements
    def bundle(v: int) -> Bundle:
        rows = np.flatnonzero(g.i == v)
        return Bundle(to=g.j[rows], t=g.t[rows], R=g.R[rows])

    mine = bundle(0)
    with pytest.raises(SwarmposeError, match="no measurements from neighbour 4"):
        build_local(0, mine, {1: bundle(1)})
    other = Bundle(to=np.array([3]), t=np.zeros((1, 3)), R=np.eye(3)[None])
    with pytest.raises(SwarmposeError, match="no measurement of agent 0"):
        build_local(0, mine, {1: other, 4: other})
    with pytest.raises(SwarmposeError, match="unknown consistency"):
        build_local(0, mine, {}, "nearly")
    loc = locals_from_graph(g)[0]
    with pytest.raises(SwarmposeError, match="unknown mode"):
        velocities(loc, np.zeros(3), np.zeros(3), np.zeros((2, 3)), np.zeros((2, 3)), "spin")
    with pytest.raises(SwarmposeError, match="at least one neighbour"):
        step_size(0)


def test_the_agent_estimator_never_takes_a_non_finite_step() -> None:
    """Neighbour values that are finite (so the wire admits them) but absurd overflow the law: the
    step is not taken and the estimate stays what it was; with sane values it moves again."""
    from swarmpose.consensus import messages
    from swarmpose.consensus.estimator import ConsensusEstimator
    from swarmpose.problem.local import local_problem

    scenario = paper_ring(5, seed=1)
    agents = {a: ConsensusEstimator(local_problem(scenario, a)) for a in range(5)}
    me = agents[0]
    me.start({j: accepted(messages.decode_measurements(agents[j].meas_payload(), j)) for j in me.neighbours})
    t0, x0 = me.t.copy(), me.x.copy()
    absurd = {j: messages.State(id=j, inc=1, k=1, t=np.full(3, 1e308), x=np.full(3, 1e308), stamp=0.0)
              for j in me.neighbours}
    me.step(absurd)
    assert np.array_equal(me.t, t0) and np.array_equal(me.x, x0)
    sane = {j: accepted(messages.decode_state(agents[j].state_payload(1, 1, 0.0), j)) for j in me.neighbours}
    me.step(sane)
    assert np.all(np.isfinite(me.t)) and not np.array_equal(me.t, t0)
