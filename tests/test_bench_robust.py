"""``swarmpose bench robust``: the files it finds, and one case's rows scored against independent counts."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from swarmpose.pgo.pipeline import solve
from swarmpose.pgo.robust import inlier_graph
from swarmpose.tools.bench.deadline import call_within
from swarmpose.tools.bench.robust import RobustBench, bench_case, bench_files, in_gauge_of, score, table
from swarmpose.tools.cli import main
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


def _spin_forever(pid_file: Path) -> None:
    pid_file.write_text(str(os.getpid()))
    while True:
        pass


def test_a_late_call_is_stopped_and_its_child_reaped(tmp_path: Path) -> None:
    pid_file = tmp_path / "pid"
    start = time.perf_counter()
    out = call_within(lambda: _spin_forever(pid_file), 0.5)
    assert not out.finished and out.value is None
    assert 0.5 <= out.seconds <= time.perf_counter() - start < 30.0 and out.cpu_s >= 0.0
    pid = int(pid_file.read_text())
    assert pid != os.getpid() and not Path(f"/proc/{pid}").exists()  # killed and reaped: no zombie left


def test_a_call_in_time_returns_its_value_and_a_failure_raises() -> None:
    out = call_within(lambda: (os.getpid(), np.arange(5) ** 2), 120.0)
    assert out.finished and out.value[0] != os.getpid() and out.value[1].tolist() == [0, 1, 4, 9, 16]
    assert 0.0 <= out.cpu_s and 0.0 <= out.seconds < 120.0
    with pytest.raises(RuntimeError, match="failed in its child"):
        call_within(lambda: 1 / 0, 120.0)


def test_gtsam_under_a_time_limit_gives_the_in_process_rows_or_says_it_did_not_finish() -> None:
    pytest.importorskip("gtsam")
    graph = random_graph(np.random.default_rng(4), n=30, loops=80, d=3, rot_std=0.01, trans_std=0.02)[0]
    inline = bench_case(graph, 0.1, 2, use_gtsam=True)["gtsam"]
    forked = bench_case(graph, 0.1, 2, use_gtsam=True, gtsam_timeout=300.0)["gtsam"]
    keys = ("rejected", "true_positives", "precision", "recall", "inlier_cost", "rms_m")
    assert inline["finished"] and forked["finished"] and all(forked[k] == inline[k] for k in keys)
    late = bench_case(graph, 0.1, 2, use_gtsam=True, gtsam_timeout=1e-6)
    assert late["gtsam"]["finished"] is False and late["gtsam"]["timeout_s"] == 1e-6
    assert set(late["gtsam"]) == {"finished", "timeout_s", "time_s", "cpu_s"}
    assert "| gtsam | did not finish within 1e-06 s | — |" in table([{"file": "g", **late}])


@pytest.mark.parametrize("value", ["0", "-1", "x"])
def test_a_time_limit_must_be_positive(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["bench", "robust", "--gtsam-timeout", value])
    assert exit_.value.code == 2 and "--gtsam-timeout" in capsys.readouterr().err


def test_a_team_row_rejects_the_centralized_set_and_is_scored_in_the_optimums_gauge() -> None:
    graph = random_graph(np.random.default_rng(4), n=30, loops=80, d=3, rot_std=0.01, trans_std=0.02)[0]
    row = bench_case(graph, 0.1, 2, use_gtsam=False, agents=(3,))
    team, central = row["team-3"], row["gnc-tls"]
    assert team["done"] and team["same_as_centralized"] and team["rejected"] == central["rejected"] == 8
    assert (team["precision"], team["recall"]) == (1.0, 1.0) and team["rounds"] > 0 and team["cpu_s"] > 0.0
    assert abs(team["inlier_cost_excess"]) < 1e-6 and team["rms_m"] < 1e-4
    assert "| team-3 (" in table([{"file": "g", **row}]) and "; the gnc-tls set) |" in table([{"file": "g", **row}])


@given(st.integers(0, 2**32 - 1))
@settings(max_examples=50, deadline=None)
def test_moving_into_a_gauge_undoes_any_rigid_motion(seed: int) -> None:
    rng = np.random.default_rng(seed)
    R = Rotation.random(20, random_state=rng).as_matrix()
    t = rng.normal(size=(20, 3))
    turn, shift = Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3) * 10
    moved_t, moved_R = t @ turn.T + shift, turn @ R  # the same poses in another gauge
    back_t, back_R = in_gauge_of(moved_t, moved_R, t, R)
    assert np.allclose(back_t, t, atol=1e-9) and np.allclose(back_R, R, atol=1e-12)


@pytest.mark.parametrize("value", ["1", "4,x", ""])
def test_team_sizes_are_at_least_two(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["bench", "robust", "--agents", value])
    assert exit_.value.code == 2 and "--agents" in capsys.readouterr().err
