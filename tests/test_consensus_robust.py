"""The consensus estimator's pairwise test for wrong edges (swarmpose.consensus.robust, docs/robust-consensus.md).

Independent truths: scipy's χ² quantiles; the covariance of the disagreement against a Monte Carlo
of the generators' own noise model; the side list of wrong measurements written by ``scenario
corrupt``; the non-robust run (bit for bit when nothing is dropped); the agents' own start-up from
the wire payloads they serve.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chi2

from swarmpose.consensus.estimator import ConsensusEstimator
from swarmpose.consensus.judge import ConsensusJudge
from swarmpose.consensus.messages import decode_measurements
from swarmpose.consensus.problem import build_problem
from swarmpose.consensus.robust import (
    PairwiseTest,
    chi2_quantile,
    covariance,
    default_threshold,
    disagreement,
    from_noise,
    robust_test,
)
from swarmpose.errors import SwarmposeError
from swarmpose.geometry import pose, rotation
from swarmpose.pgo.robust import default_threshold as gnc_threshold
from swarmpose.problem.local import local_problem
from swarmpose.problem.scenario import Scenario
from swarmpose.tools.scenarios.corrupt import corrupt_scenario
from swarmpose.tools.scenarios.generators import paper_ring, random_geometric
from swarmpose.tools.simulation import SimulateOptions, simulate
from swarmpose.tools.simulation.consensus import run_sync
from tests.runtime_helpers import accepted


@settings(max_examples=60, deadline=None)
@given(p=st.floats(0.001, 0.9999), dof=st.integers(1, 12))
def test_chi2_quantile_matches_scipy(p: float, dof: int) -> None:
    assert chi2_quantile(p, dof) == pytest.approx(chi2.ppf(p, dof), rel=1e-9)


def test_default_threshold_is_the_0_9999_quantile_of_d_plus_r_dof() -> None:
    assert default_threshold(2) == pytest.approx(chi2.ppf(0.9999, 3), rel=1e-9)
    assert default_threshold(3) == pytest.approx(chi2.ppf(0.9999, 6), rel=1e-9)
    assert chi2_quantile(0.99, 6) == pytest.approx(gnc_threshold(3), rel=1e-9)  # the centralized GNC's


def _noisy_pairs(rng: np.random.Generator, d: int, sigma_t: float, sigma_r: float, count: int,
                 t_i: np.ndarray, R_i: np.ndarray, t_j: np.ndarray, R_j: np.ndarray) -> tuple[np.ndarray, ...]:
    """``count`` independent measurements of both directions, the generators' noise model."""
    t_ab, R_ab = pose.relative(t_i, R_i, t_j, R_j)
    t_ba, R_ba = pose.relative(t_j, R_j, t_i, R_i)
    ta = t_ab + rng.normal(0.0, sigma_t, (count, d))
    tb = t_ba + rng.normal(0.0, sigma_t, (count, d))
    Ra = R_ab @ rotation.isotropic_noise(rng, d, sigma_r, count)
    Rb = R_ba @ rotation.isotropic_noise(rng, d, sigma_r, count)
    return ta, Ra, tb, Rb


@pytest.mark.parametrize("d", [2, 3])
def test_covariance_matches_a_monte_carlo_of_the_noise_model(d: int) -> None:
    rng = np.random.default_rng(4)
    R = rotation.random(rng, d, 2)
    t = rng.uniform(-3, 3, (2, d))
    sigma_t, sigma_r = 0.05, math.radians(0.5)
    ta, Ra, tb, Rb = _noisy_pairs(rng, d, sigma_t, sigma_r, 40000, t[0], R[0], t[1], R[1])
    e = np.stack([disagreement(ta[k], Ra[k], tb[k], Rb[k]) for k in range(len(ta))])
    t_ab, R_ab = pose.relative(t[0], R[0], t[1], R[1])
    t_ba, _ = pose.relative(t[1], R[1], t[0], R[0])
    S = covariance(R_ab, t_ba, sigma_t, sigma_r)
    empirical = np.cov(e.T)
    assert np.linalg.norm(empirical - S) / np.linalg.norm(S) < 0.03
    assert np.abs(e.mean(axis=0)).max() < 4 * math.sqrt(S.diagonal().max() / len(e))


@pytest.mark.parametrize("d", [2, 3])
def test_inlier_statistic_is_chi2_with_d_plus_r_dof_at_the_paper_noise(d: int) -> None:
    rng = np.random.default_rng(5)
    sigma_t, sigma_r = math.sqrt(0.1), math.radians(math.sqrt(10.0))
    dof = d + rotation.rotation_dim(d)
    test = PairwiseTest(sigma_t, sigma_r, chi2_quantile(0.99, dof))
    count = 20000
    s = np.empty(count)
    for k in range(count):
        R = rotation.random(rng, d, 2)
        t = rng.uniform(-2, 2, (2, d))
        ta, Ra, tb, Rb = _noisy_pairs(rng, d, sigma_t, sigma_r, 1, t[0], R[0], t[1], R[1])
        s[k] = test.statistic(ta[0], Ra[0], tb[0], Rb[0])
    assert s.mean() == pytest.approx(dof, rel=0.03)
    above = float(np.mean(s > test.threshold))
    assert abs(above - 0.01) < 4 * math.sqrt(0.01 * 0.99 / count)


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.sampled_from([2, 3]), a=st.integers(0, 50), b=st.integers(0, 50))
def test_both_agents_of_an_edge_compute_the_same_float(seed: int, d: int, a: int, b: int) -> None:
    if a == b:
        return
    rng = np.random.default_rng(seed)
    test = PairwiseTest(0.3, 0.05, 16.0)
    ta, tb = rng.normal(size=(1, d)) * 5, rng.normal(size=(1, d)) * 5
    Ra, Rb = rotation.random(rng, d, 1), rotation.random(rng, d, 1)
    from_a = test.statistics(a, np.array([b]), ta, Ra, tb, Rb)
    from_b = test.statistics(b, np.array([a]), tb, Rb, ta, Ra)
    assert from_a[0] == from_b[0]


def _corrupted(n: int = 60, seed: int = 2, fraction: float = 0.05) -> tuple[Scenario, Scenario, list[tuple[int, int]]]:
    clean = random_geometric(n, seed)
    dirty, outliers = corrupt_scenario(clean, fraction, seed)
    wrong = sorted({(min(o["from"], o["to"]), max(o["from"], o["to"])) for o in outliers})
    return clean, dirty, wrong


def test_the_dropped_set_is_exactly_the_wrong_edges() -> None:
    clean, dirty, wrong = _corrupted()
    assert len(wrong) >= 5
    assert build_problem(dirty, "translation", robust=from_noise(dirty.noise, 3)).rejected == wrong
    # at the 0.99 quantile every wrong edge is dropped, and about 1 % of the right ones with them
    loose = from_noise(dirty.noise, 3, threshold=chi2_quantile(0.99, 6))
    dropped = build_problem(dirty, "translation", robust=loose).rejected
    assert set(wrong) <= set(dropped)
    assert 0 < len(set(dropped) - set(wrong)) <= 0.03 * (len(dirty.edges) - len(wrong))


def test_dropping_the_wrong_edges_restores_the_outlier_free_equilibrium_of_the_kept_graph() -> None:
    clean, dirty, wrong = _corrupted()
    robust = build_problem(dirty, "translation", robust=from_noise(dirty.noise, 3))
    assert robust.rejected == wrong
    # the same kept edges taken from the clean scenario: the measurements of the kept edges are the clean ones
    keep = np.array([(min(i, j), max(i, j)) not in set(wrong)
                     for i, j in zip(clean.measurements.i.tolist(), clean.measurements.j.tolist(), strict=True)])
    g = clean.measurements
    kept = replace(g, i=g.i[keep], j=g.j[keep], t=g.t[keep], R=g.R[keep], kappa=g.kappa[keep], tau=g.tau[keep])
    reference = build_problem(replace(clean, measurements=kept, derived=None), "translation")
    a = robust.equilibrium.formation(robust.stacked.translation_offsets(robust.x0))
    b = reference.equilibrium.formation(reference.stacked.translation_offsets(reference.x0))
    assert np.abs(a - b).max() < 1e-9


def test_zero_outliers_run_is_bit_equal_to_the_non_robust_one() -> None:
    scenario = paper_ring(5, 0)
    test = from_noise(scenario.noise, 3)
    robust = build_problem(scenario, "pose", robust=test)
    assert robust.rejected == []
    plain = build_problem(scenario, "pose")
    a, b = run_sync(robust, tol=1e-12), run_sync(plain, tol=1e-12)
    assert a.iterations == b.iterations
    assert np.array_equal(a.t, b.t) and np.array_equal(a.x, b.x)
    ra = simulate(scenario, SimulateOptions(robust="pairwise")).report
    rb = simulate(scenario, SimulateOptions()).report
    assert ra.pop("rejected") == [] and "rejected" not in rb
    assert ra["estimates"] == rb["estimates"] and ra["iterations"] == rb["iterations"]


def test_simulate_reports_the_dropped_ring_edge_and_converges() -> None:
    clean = paper_ring(5, 0)
    dirty, outliers = corrupt_scenario(clean, 0.5, 1)
    assert [(o["from"], o["to"]) for o in outliers] in ([(0, 4)], [(4, 0)])
    report = simulate(dirty, SimulateOptions(mode="translation", robust="pairwise")).report
    assert report["rejected"] == [{"from": 0, "to": 4, "rule": "pairwise"}]
    assert report["converged"]


def test_agents_drop_the_same_edges_as_the_simulator_from_their_wire_payloads() -> None:
    clean, dirty, wrong = _corrupted()
    test = from_noise(dirty.noise, 3)
    agents = {a: ConsensusEstimator(local_problem(dirty, a), robust=test) for a in dirty.agents()}
    served = {a: accepted(decode_measurements(e.meas_payload(), a)) for a, e in agents.items()}
    for e in agents.values():
        e.start({j: served[j] for j in e.neighbours})
    said = {(a, j) for a, e in agents.items() for j in e.rejected}
    assert all((j, a) in said for a, j in said)
    dropped = sorted((a, j) for a, j in said if a < j)
    assert dropped == build_problem(dirty, "pose", robust=test).rejected == wrong


def test_an_agent_refuses_a_neighbour_with_another_test() -> None:
    scenario = paper_ring(5, 0)
    mine = ConsensusEstimator(local_problem(scenario, 0), robust=from_noise(scenario.noise, 3))
    other = {j: ConsensusEstimator(local_problem(scenario, j)) for j in mine.neighbours}
    served = {j: accepted(decode_measurements(e.meas_payload(), j)) for j, e in other.items()}
    with pytest.raises(SwarmposeError, match="another --robust test"):
        mine.start(served)


def test_a_rejection_that_splits_the_graph_is_a_one_line_error() -> None:
    scenario = paper_ring(6, 0)
    g = scenario.measurements
    t = g.t.copy()
    for a, b in ((0, 1), (3, 4)):  # one direction of two opposite ring edges: the ring falls in two
        t[np.flatnonzero((g.i == a) & (g.j == b))] += 10.0
    dirty = replace(scenario, measurements=replace(g, t=t))
    with pytest.raises(SwarmposeError, match=r"leaves the graph in 2 parts") as info:
        build_problem(dirty, "translation", robust=from_noise(dirty.noise, 3))
    assert "\n" not in str(info.value) and "(0, 1)" in str(info.value) and "(3, 4)" in str(info.value)


def test_flags_without_the_rule_and_a_missing_noise_model_are_errors() -> None:
    with pytest.raises(SwarmposeError, match="go with --robust pairwise"):
        robust_test("none", {}, 3, threshold=3.0)
    with pytest.raises(SwarmposeError, match="needs the noise model"):
        robust_test("pairwise", {}, 3)
    assert robust_test("none", {}, 3) is None
    explicit = robust_test("pairwise", {}, 2, sigma_t=0.1, sigma_r_deg=2.0)
    assert explicit == PairwiseTest(0.1, math.radians(2.0), default_threshold(2))
    with pytest.raises(SwarmposeError, match="must be positive"):
        PairwiseTest(0.1, -1.0, 3.0)


def test_the_observer_judge_names_the_dropped_edges_from_the_agents_payloads() -> None:
    clean, dirty, wrong = _corrupted()
    test = from_noise(dirty.noise, 3)
    served = {a: accepted(decode_measurements(ConsensusEstimator(local_problem(dirty, a), robust=test).meas_payload(),
                                              a)) for a in dirty.agents()}
    judge = ConsensusJudge(served, dirty)
    assert judge.extra_report({}) == {"rejected": [{"from": a, "to": b, "rule": "pairwise"} for a, b in wrong]}
    plain = {a: accepted(decode_measurements(ConsensusEstimator(local_problem(dirty, a)).meas_payload(), a))
             for a in dirty.agents()}
    assert ConsensusJudge(plain, dirty).extra_report({}) == {}


def test_an_isolated_agent_keeps_its_estimate() -> None:
    scenario = paper_ring(5, 0)
    g = scenario.measurements
    t = g.t.copy()
    for a, b in ((0, 1), (0, 4)):  # both of agent 0's edges wrong: it is left alone
        t[np.flatnonzero((g.i == a) & (g.j == b))] += 10.0
    dirty = replace(scenario, measurements=replace(g, t=t))
    test = from_noise(dirty.noise, 3)
    agents = {a: ConsensusEstimator(local_problem(dirty, a), robust=test) for a in dirty.agents()}
    served = {a: accepted(decode_measurements(e.meas_payload(), a)) for a, e in agents.items()}
    for e in agents.values():
        e.start({j: served[j] for j in e.neighbours})
    assert agents[0].rejected == (1, 4) and agents[1].rejected == (0,) and agents[4].rejected == (0,)
    before = agents[0].t.copy()
    agents[0].step({})
    assert np.array_equal(agents[0].t, before) and agents[0].residual() == 0.0
