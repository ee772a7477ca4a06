"""``swarmpose bench robust``: the files it finds, and one case's rows scored against independent counts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swarmpose.pgo.pipeline import solve
from swarmpose.pgo.robust import inlier_graph
from swarmpose.tools.bench.robust import RobustBench, bench_case, bench_files, score
from swarmpose.tools.scenarios.corrupt import corrupt
from tests.conftest import SHIPPED_DIR
from tests.test_pgo_cost import random_graph


def test_an_absent_datasets_folder_leaves_the_shipped_graphs(tmp_path: Path) -> None:
    files = bench_files(RobustBench(datasets=str(tmp_path / "absent")))
    assert [p.name for p in files] == sorted(p.name for p in SHIPPED_DIR.glob("*.g2o"))
    only = bench_files(RobustBench(datasets=str(tmp_path / "absent"), files=("intel.g2o",)))
    assert [p.name for p in only] == ["intel.g2o"]


def test_score_counts_hits() -> None:
    graph = random_graph(np.random.default_rng(0), n=10, loops=8, d=2)[0]
    clean = solve(graph)
    row = score(np.array([3, 12, 15]), np.array([12, 15, 16, 17]), graph, (clean.t, clean.cost.total),
                clean.t, clean.R, 1.5)
    assert (row["precision"], row["recall"]) == (pytest.approx(2 / 3), 0.5)
    assert row["inlier_cost_excess"] == 0.0 and row["rms_m"] == 0.0 and row["time_s"] == 1.5


def test_a_case_scores_gnc_and_plain_rs_ps() -> None:
    pytest.importorskip("gtsam")
    graph = random_graph(np.random.default_rng(4), n=30, loops=80, d=3, rot_std=0.01, trans_std=0.02)[0]
    row = bench_case(graph, 0.1, 2, use_gtsam=True)
    truth = np.array([o["edge"] for o in corrupt(graph, 0.1, 2).outliers])
    assert row["outliers"] == truth.size == 8
    ours = row["gnc-tls"]
    assert (ours["precision"], ours["recall"]) == (1.0, 1.0) and abs(ours["inlier_cost_excess"]) < 1e-6
    assert ours["rms_m"] < 1e-6
    inliers = inlier_graph(corrupt(graph, 0.1, 2).graph, truth)
    assert row["inlier_optimum"] == pytest.approx(solve(inliers).cost.total, rel=1e-12)
    assert row["rs+ps"]["rejected"] == 0 and row["rs+ps"]["recall"] == 0.0
    assert row["rs+ps"]["inlier_cost_excess"] > 1.0  # the outliers bend the plain solution
    assert row["gtsam"]["recall"] == 1.0
    assert all(row[m]["cpu_s"] > 0.0 for m in ("gnc-tls", "rs+ps", "gtsam"))
