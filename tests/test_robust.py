"""Robust solve (GNC-TLS / GNC-GM around RS+PS): rejected sets checked exactly, zero outliers equal to
the plain solve, the CLI's ``rejected``/``weights`` keys and inlier graph, the weight functions."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmpose.geometry import rotation
from swarmpose.pgo.pipeline import solve
from swarmpose.pgo.robust import (
    GNC_GM,
    GNC_TLS,
    RobustOptions,
    chi2_quantile,
    chi2_tails,
    default_threshold,
    gm_weights,
    inlier_graph,
    residuals,
    solve_robust,
    tls_weights,
)
from swarmpose.problem.graph import PoseGraph
from swarmpose.tools.formats.g2o import read_g2o, write_g2o
from tests.conftest import SHIPPED_DIR
from tests.test_pgo_cost import random_graph

RunCli = Callable[..., tuple[int, str, str]]
WRONG = np.array([35, 41, 60, 97])  # loop closures (index ≥ n − 1 = 29) made wrong


def graph_with_outliers(d: int, seed: int = 4) -> PoseGraph:
    """A 30-pose chain with 80 loop closures (each measurement on many cycles, so that which one is
    wrong is determined even with the odometry untrusted), small noise, and the measurements
    :data:`WRONG` turned by 90° and moved by 5 m per axis (each far beyond c̄² for its weights)."""
    rng = np.random.default_rng(seed)
    graph = random_graph(rng, n=30, loops=80, d=d, rot_std=0.01, trans_std=0.02)[0]
    t, R = graph.t.copy(), graph.R.copy()
    t[WRONG] += 5.0
    r = 3 if d == 3 else 1
    R[WRONG] = R[WRONG] @ rotation.exp(np.full((WRONG.size, r), np.pi / 2 / np.sqrt(r)))
    return replace(graph, t=t, R=R, rotation_source=None)


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("loss", [GNC_TLS, GNC_GM])
@pytest.mark.parametrize("trust", [False, True])
def test_the_known_outliers_are_rejected_exactly(d: int, loss: str, trust: bool) -> None:
    graph = graph_with_outliers(d)
    fit = solve_robust(graph, RobustOptions(loss=loss, trust_odometry=trust))
    assert fit.rejected.tolist() == WRONG.tolist()
    assert np.all(fit.weights[WRONG] < 0.25) and np.all(np.delete(fit.weights, WRONG) > 0.9)
    # a second method: the plain solve of the graph without the wrong measurements — TLS ends with
    # weights 0 and 1, so at its optimum; GM's weights stay between (the outliers' ≈ (c̄²/r²)²)
    clean = solve(inlier_graph(graph, WRONG))
    tol = 1e-6 if loss == GNC_TLS else 0.1
    np.testing.assert_allclose(fit.solution.t, clean.t, atol=tol)
    np.testing.assert_allclose(fit.solution.R, clean.R, atol=tol)


def test_zero_outliers_give_the_plain_solution_exactly() -> None:
    graph = read_g2o(SHIPPED_DIR / "intel.g2o")
    plain = solve(graph)
    for loss in (GNC_TLS, GNC_GM):
        fit = solve_robust(graph, RobustOptions(loss=loss))
        assert fit.rejected.size == 0 and np.all(fit.weights == 1.0) and fit.updates == 0
        assert np.array_equal(fit.solution.t, plain.t) and np.array_equal(fit.solution.R, plain.R)
        assert fit.solution.cost.total == plain.cost.total
    assert residuals(graph, plain.t, plain.R).max() < default_threshold(2)


def test_default_thresholds_are_the_chi_square_quantiles() -> None:
    # χ²(0.99) quantiles of 3 and 6 degrees of freedom, from the tables
    assert default_threshold(2) == pytest.approx(11.3449, abs=1e-4)
    assert default_threshold(3) == pytest.approx(16.8119, abs=1e-4)


@settings(max_examples=200, deadline=None)
@given(p=st.floats(1e-9, 1.0 - 1e-9), k=st.integers(1, 12))
def test_chi_square_quantile_and_tails_match_scipy(p: float, k: int) -> None:
    """The closed-form χ² tails and their bisected inverse against scipy.stats."""
    from scipy.stats import chi2

    x = chi2_quantile(p, k)
    assert x == pytest.approx(chi2.ppf(p, k), rel=1e-10)
    lower, upper = chi2_tails(x, k)
    assert lower == pytest.approx(chi2.cdf(x, k), rel=1e-12) and upper == pytest.approx(chi2.sf(x, k), rel=1e-12)


def test_cli_reports_rejected_and_weights_and_writes_the_inlier_graph(run_cli: RunCli, tmp_path: Path) -> None:
    graph = graph_with_outliers(3)
    src, out, report = tmp_path / "wrong.g2o", tmp_path / "inliers.g2o", tmp_path / "r.json"
    write_g2o(src, graph)
    code, _, err = run_cli("solve", src, "--robust", "gnc-tls", "--trust-odometry", "--out", out, "--json", report,
                           "--quiet")
    assert code == 0, err
    doc = json.loads(report.read_text())
    assert [r["edge"] for r in doc["rejected"]] == WRONG.tolist()
    assert [(r["from"], r["to"]) for r in doc["rejected"]] == list(zip(graph.i[WRONG].tolist(), graph.j[WRONG].tolist(),
                                                                       strict=True))
    assert all(r["weight"] == 0.0 for r in doc["rejected"]) and len(doc["weights"]) == graph.m
    assert doc["robust"]["loss"] == "gnc-tls" and doc["robust"]["threshold"] == pytest.approx(16.8119, abs=1e-4)
    kept = read_g2o(out)
    assert kept.m == graph.m - WRONG.size
    assert kept.initial_t is not None and kept.initial_R is not None
    again = solve(kept)
    assert again.cost.total == pytest.approx(doc["cost"], rel=1e-6)


def test_cli_without_outliers_matches_the_plain_report(run_cli: RunCli, tmp_path: Path) -> None:
    src = SHIPPED_DIR / "intel.g2o"
    plain, robust = tmp_path / "p.json", tmp_path / "r.json"
    assert run_cli("solve", src, "--json", plain, "--quiet")[0] == 0
    assert run_cli("solve", src, "--robust", "gnc-gm", "--json", robust, "--quiet")[0] == 0
    a, b = json.loads(plain.read_text()), json.loads(robust.read_text())
    assert b["cost"] == a["cost"] and b["rejected"] == [] and b["weights"] == [1.0] * a["m"]


@pytest.mark.parametrize(("flags", "code", "message"), [
    (("--threshold", "3"), 1, "go with --robust"),
    (("--trust-odometry",), 1, "go with --robust"),
    (("--robust", "gnc-tls", "--method", "rs"), 1, "--robust runs chordal + RS + PS"),
    (("--robust", "gnc-tls", "--threshold", "0"), 2, "expected a number in (0, ∞)"),
    (("--robust", "huber"), 2, "invalid choice"),
])
def test_bad_robust_flags_are_one_line_errors(run_cli: RunCli, flags: tuple[str, ...], code: int,
                                             message: str) -> None:
    got, _, err = run_cli("solve", SHIPPED_DIR / "intel.g2o", "--quiet", *flags)
    assert got == code and message in err and len(err.strip().splitlines()) == 1


@settings(max_examples=200, deadline=None)
@given(c2=st.floats(0.1, 100.0), mu=st.floats(1e-6, 1e6), r2=st.lists(st.floats(0.0, 1e6), min_size=2, max_size=30))
def test_tls_weights_are_monotone_in_0_1_and_continuous(c2: float, mu: float, r2: list[float]) -> None:
    x = np.sort(np.array(r2))
    w = tls_weights(x, c2, mu)
    assert np.all((w >= 0.0) & (w <= 1.0)) and np.all(np.diff(w) <= 1e-12)
    inner, outer = mu / (mu + 1.0) * c2, (mu + 1.0) / mu * c2
    # the middle formula meets 1 at the inner edge and 0 at the outer one (GNC, Example 4)
    eps = 1e-9 / (1.0 + mu)  # the slope of the middle part grows like μ
    edges = tls_weights(np.array([inner * (1 + eps), outer * (1 - eps)]), c2, mu)
    np.testing.assert_allclose(edges, [1.0, 0.0], atol=1e-4)


@settings(max_examples=100, deadline=None)
@given(c2=st.floats(0.1, 100.0), r2=st.floats(0.0, 1e4))
def test_gm_weights_minimise_the_black_rangarajan_dual(c2: float, r2: float) -> None:
    """w(r²) of GM at μ minimises w·r² + μc̄²(√w − 1)² (GNC, Example 2) over w ∈ [0, 1]: a grid search."""
    mu = 2.0
    grid = np.linspace(0.0, 1.0, 20001)
    best = grid[np.argmin(grid * r2 + mu * c2 * (np.sqrt(grid) - 1.0) ** 2)]
    assert gm_weights(np.array([r2]), c2, mu)[0] == pytest.approx(best, abs=1e-3)


@pytest.mark.parametrize("d", [2, 3])
def test_readmission_returns_wrongly_rejected_inliers(d: int) -> None:
    """The final TLS stage (binary descent, then re-admission) started from a set that also rejects
    six inliers ends with exactly the wrong measurements rejected, at the plain solve without them."""
    from swarmpose.pgo.cost import ISOTROPIC
    from swarmpose.pgo.linearise import LEVER_ESTIMATE
    from swarmpose.pgo.pattern import PosePattern
    from swarmpose.pgo.pipeline import anchor_of
    from swarmpose.pgo.robust import _Settings, _tls_descent, trusted_measurements

    graph = graph_with_outliers(d)
    w = np.ones(graph.m)
    w[WRONG] = 0.0
    w[[30, 44, 52, 71, 88, 101]] = 0.0
    anchor = anchor_of(graph)
    s = _Settings(anchor, PosePattern(graph.n, graph.i, graph.j, anchor.free), ISOTROPIC, 1e-7, 1e-7, 100,
                  LEVER_ESTIMATE)
    start = solve(inlier_graph(graph, np.flatnonzero(w == 0.0)))
    c2 = default_threshold(d)
    w, t, R, _ = _tls_descent(graph, w, start.t, start.R, c2, trusted_measurements(graph, True), s)
    assert np.flatnonzero(w == 0.0).tolist() == WRONG.tolist()
    clean = solve(inlier_graph(graph, WRONG))
    np.testing.assert_allclose(t, clean.t, atol=1e-6)
