"""``bench robust-consensus`` (tools/bench/robust_consensus.py) on cases with a closed-form answer."""

from __future__ import annotations

import pytest

from swarmpose.tools.bench.robust_consensus import case, summary, table


def test_on_a_ring_the_equilibrium_residual_is_the_same_on_every_edge() -> None:
    """One cycle has one redundancy: least squares spreads the misclosure evenly (each edge's residual
    is misclosure/5), so the residual cannot say which edge is wrong; the pairwise test can."""
    row = case("paper-ring-5", 0, 0.5, False, "translation")
    res = row["residual"]
    assert res["outlier_median"] == pytest.approx(res["inlier_median"], rel=1e-9)
    assert res["inlier_max"] == pytest.approx(res["inlier_median"], rel=1e-9)
    assert row["pairwise"]["outliers_above"] == 1.0 and row["pairwise"]["inliers_above"] == 0.0
    assert row["rule"] == {"dropped": 1, "wrong": 1, "true_positives": 1, "precision": 1.0, "recall": 1.0,
                           "connected": True}


def test_a_consistent_wrong_pair_is_invisible_to_the_pairwise_test() -> None:
    """``add`` makes both directions exact inverses of one random pose: zero disagreement."""
    row = case("random-geometric-100", 0, 0.01, True, "translation")
    assert row["wrong_edges"] > 0
    assert row["pairwise"]["outliers_above"] == 0.0 and row["pairwise"]["outlier_median"] < 1e-20
    assert row["residual"]["outliers_above"] > 0.5  # the residual does see them, with many inliers (measured)
    lines = table({"summary": summary([row])}).splitlines()
    assert len(lines) == 3 and "random-geometric-100 | 0.01 | add | translation | 1 |" in lines[2]
