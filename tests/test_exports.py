"""A run's estimate out of swarmpose (``--out``, ``--tum``, ``--bag``, ``--truth``), read back by
independent readers: GTSAM's ``readG2o`` for the g2o file, evo's TUM reader and its APE for the
trajectory, ``rosbags`` for the bag — each compared with the report's ``poses``."""

from __future__ import annotations

import json
import os
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gtsam
import numpy as np
import pytest

from swarmpose.errors import SwarmposeError
from swarmpose.geometry import so3
from swarmpose.problem.scenario import load_scenario, save_scenario
from swarmpose.tools.exports import TeamFiles, export_team
from swarmpose.tools.formats.bag import DISTANCE_TOPIC, POSES_TOPIC, TF_TOPIC
from swarmpose.tools.formats.g2o import read_g2o, write_g2o
from swarmpose.tools.formats.poses import read_pose_entries
from swarmpose.tools.scenarios.generators import from_g2o, paper_ring
from swarmpose.tools.verdicts import TeamResult
from tests.conftest import swarmpose_command
from tests.runtime_helpers import spawn_team
from tests.test_bag import check_pose, read_bag
from tests.test_pgo_cost import random_graph

Cli = Callable[..., tuple[int, str, str]]


def report_poses(report: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ids, _, t, R = read_pose_entries(report["poses"])
    return ids, t, R


def write_rows(path: Path, rows: np.ndarray) -> None:
    path.write_text("".join(" ".join(repr(float(v)) for v in row) + "\n" for row in rows))


def check_g2o_with_gtsam(path: Path, ids: np.ndarray, t: np.ndarray, R: np.ndarray, edges: int) -> None:
    """GTSAM reads the file's VERTEX lines as the report's poses, and as many factors as measurements."""
    three_d = t.shape[1] == 3
    factors, values = gtsam.readG2o(str(path), three_d)
    assert factors.size() == edges and values.size() == len(ids)
    for k, a in enumerate(ids.tolist()):
        if three_d:
            pose = values.atPose3(a)
            assert np.abs(pose.translation() - t[k]).max() <= 1e-12
            assert np.abs(pose.rotation().matrix() - R[k]).max() <= 1e-12
        else:
            pose2 = values.atPose2(a)
            assert np.abs(np.array([pose2.x(), pose2.y()]) - t[k]).max() <= 1e-12
            assert abs(pose2.theta() - np.arctan2(R[k, 1, 0], R[k, 0, 0])) <= 1e-12


def check_tum_with_evo(path: Path, stamps: np.ndarray, t: np.ndarray, R: np.ndarray) -> None:
    """evo's TUM reader gives back ``stamps`` and the poses (2-D ones at z = 0)."""
    from evo.tools import file_interface

    trajectory = file_interface.read_tum_trajectory_file(str(path))
    assert np.array_equal(trajectory.timestamps, stamps)
    xyz = trajectory.positions_xyz
    assert np.abs(xyz[:, : t.shape[1]] - t).max() <= 1e-12
    if t.shape[1] == 3:
        assert np.abs(np.array(trajectory.poses_se3)[:, :3, :3] - R).max() <= 1e-12
    else:
        assert np.all(xyz[:, 2] == 0.0)


def simulated_curve(report: dict[str, Any]) -> tuple[list[float], np.ndarray]:
    """A simulation report's curve: steps, and the relative distance or cost gap at each."""
    history = report["history"]
    if "log10_distance" in history:
        return history["iteration"], 10.0 ** np.array(history["log10_distance"])
    f_star = report["cost_centralized"]
    return history["rounds"], (np.array(history["cost"]) - f_star) / f_star


@pytest.mark.parametrize("estimator, dimension", [("consensus", 3), ("consensus", 2), ("gauss-newton", 3)])
def test_simulate_writes_the_reported_poses_as_g2o_tum_and_bag(run_cli: Cli, tmp_path: Path, estimator: str,
                                                               dimension: int) -> None:
    scenario = paper_ring(5, seed=1, dimension=dimension)
    save_scenario(scenario, tmp_path / "ring.json")
    files = {"--out": tmp_path / "team.g2o", "--tum": tmp_path / "team.txt", "--bag": tmp_path / "team.mcap",
             "--json": tmp_path / "sim.json"}
    code, out, err = run_cli("simulate", tmp_path / "ring.json", "--estimator", estimator,
                             *[str(v) for pair in files.items() for v in pair])
    assert code == 0, err
    for flag in ("--out", "--tum", "--bag"):
        assert f"wrote {files[flag]}" in out
    report = json.loads(files["--json"].read_text())
    ids, t, R = report_poses(report)
    assert np.array_equal(ids, np.arange(5))
    check_g2o_with_gtsam(files["--out"], ids, t, R, read_g2o(files["--out"]).m)
    if estimator == "consensus":
        assert read_g2o(files["--out"]).m == scenario.measurements.m
    check_tum_with_evo(files["--tum"], ids.astype(float), t, R)
    counts, messages = read_bag(files["--bag"])
    assert counts[POSES_TOPIC] == counts[TF_TOPIC] == 1
    (_, poses), = messages[POSES_TOPIC]
    for k, p in enumerate(poses.poses):
        check_pose(p.position, p.orientation, t[k], R[k])
    steps, values = simulated_curve(report)
    assert [s for s, _ in messages[DISTANCE_TOPIC]] == [int(k * 1e9) for k in steps]
    assert np.allclose([m.data for _, m in messages[DISTANCE_TOPIC]], values, rtol=1e-12, atol=0)


def test_no_estimate_to_write_is_an_error_naming_the_files(tmp_path: Path) -> None:
    """A run that saw no team, or whose team diverged (no ``poses``), writes no file and says which."""
    files = TeamFiles(g2o=str(tmp_path / "team.g2o"), tum=str(tmp_path / "team.txt"))
    graph = paper_ring(5, seed=1).measurements
    for result in (TeamResult(3, {"poses": []}), TeamResult(4, {"poses": []}, graph)):
        with pytest.raises(SwarmposeError, match=r"no complete team estimate .*team.g2o, .*team.txt not written"):
            export_team(result, files)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("flag, name, message", [("--out", "team.txt", "must name a .g2o file"),
                                                 ("--bag", "team.bag", "must name a .mcap file"),
                                                 ("--tum", "missing/team.txt", "does not exist")])
def test_export_paths_are_checked_before_the_run(run_cli: Cli, tmp_path: Path, flag: str, name: str,
                                                 message: str) -> None:
    for command in (["spawn", tmp_path / "absent.json"], ["observe"], ["simulate", tmp_path / "absent.json"],
                    ["demo"]):
        code, _, err = run_cli(*command, flag, tmp_path / name)
        assert code == 2 and message in err, (command, err)


def test_solve_truth_is_evos_ape_and_the_tum_file_carries_the_truths_stamps(run_cli: Cli, tmp_path: Path) -> None:
    """A TUM truth of real time stamps (matched by order): the report's ``ape`` is evo's APE of the
    written trajectory against that truth, and the written trajectory carries the truth's stamps."""
    from evo.core import metrics, sync
    from evo.tools import file_interface

    graph, t_true, R_true = random_graph(np.random.default_rng(4), n=40, loops=30, rot_std=0.02, trans_std=0.05)
    write_g2o(tmp_path / "g.g2o", graph)
    write_rows(tmp_path / "truth.txt", np.column_stack([1.7e9 + 0.1 * np.arange(40), t_true,
                                                         so3.to_quaternion(R_true)]))
    code, _, err = run_cli("solve", tmp_path / "g.g2o", "--truth", tmp_path / "truth.txt", "--tum",
                           tmp_path / "sol.txt", "--json", tmp_path / "sol.json")
    assert code == 0, err
    ape = json.loads((tmp_path / "sol.json").read_text())["ape"]
    truth = file_interface.read_tum_trajectory_file(str(tmp_path / "truth.txt"))
    estimate = file_interface.read_tum_trajectory_file(str(tmp_path / "sol.txt"))
    assert np.array_equal(estimate.timestamps, truth.timestamps)
    truth, estimate = sync.associate_trajectories(truth, estimate)
    estimate.align(truth)
    for relation, key in ((metrics.PoseRelation.translation_part, "translation_m"),
                          (metrics.PoseRelation.rotation_angle_deg, "rotation_deg")):
        metric = metrics.APE(relation)
        metric.process_data((truth, estimate))
        assert ape[key]["rms"] == pytest.approx(metric.get_statistic(metrics.StatisticsType.rmse), rel=1e-9)
        assert ape[key]["max"] == pytest.approx(metric.get_statistic(metrics.StatisticsType.max), rel=1e-9)


def test_from_g2o_truth_becomes_the_scenarios_truth(run_cli: Cli, tmp_path: Path) -> None:
    """``scenario from-g2o --truth`` stores a KITTI file's poses as the truth (by order), ``scenario truth
    --tum`` writes them back stamped by id, and a truth of another count is refused in one line."""
    graph, t_true, R_true = random_graph(np.random.default_rng(6), n=12, loops=6)
    write_g2o(tmp_path / "g.g2o", graph)
    kitti = np.concatenate([R_true, t_true[:, :, None]], axis=2).reshape(12, 12)
    write_rows(tmp_path / "truth.kitti", kitti)
    code, out, err = run_cli("scenario", "from-g2o", tmp_path / "g.g2o", "--agents", "3", "--truth",
                             tmp_path / "truth.kitti", "--out", tmp_path / "s.json")
    assert code == 0 and "truth from" in out, err
    scenario = load_scenario(tmp_path / "s.json")
    assert scenario.truth_t is not None and scenario.truth_R is not None
    assert np.abs(scenario.truth_t - t_true).max() <= 1e-12 and np.abs(scenario.truth_R - R_true).max() <= 1e-12
    assert from_g2o(tmp_path / "g.g2o", 3).truth_t is None
    code, _, err = run_cli("scenario", "truth", tmp_path / "s.json", "--tum", tmp_path / "truth.txt")
    assert code == 0, err
    check_tum_with_evo(tmp_path / "truth.txt", np.arange(12.0), t_true, R_true)
    write_rows(tmp_path / "short.kitti", kitti[:5])
    code, _, err = run_cli("scenario", "from-g2o", tmp_path / "g.g2o", "--truth", tmp_path / "short.kitti",
                           "--out", tmp_path / "t.json")
    assert code == 1 and "5 poses for 12" in err and len(err.strip().splitlines()) == 1


@pytest.mark.processes
def test_spawn_exports_a_real_team_and_evo_ape_agrees_with_its_report(tmp_path: Path) -> None:
    """A real 5-process team: the g2o file (GTSAM), the TUM file (evo) and the bag's last pose set
    (rosbags) are the report's poses; the report's ``ape`` is ``evo_ape tum truth team --align``'s."""
    save_scenario(paper_ring(5, seed=1), tmp_path / "ring.json")
    subprocess.run([*swarmpose_command(), "scenario", "truth", str(tmp_path / "ring.json"), "--tum",
                    str(tmp_path / "truth.txt")], check=True, capture_output=True, timeout=60)
    proc, report = spawn_team(tmp_path / "ring.json", tmp_path, "--out", str(tmp_path / "team.g2o"), "--tum",
                              str(tmp_path / "team.txt"), "--bag", str(tmp_path / "team.mcap"), "--truth",
                              str(tmp_path / "truth.txt"), "--quiet")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    ids, t, R = report_poses(report)
    check_g2o_with_gtsam(tmp_path / "team.g2o", ids, t, R, paper_ring(5, seed=1).measurements.m)
    check_tum_with_evo(tmp_path / "team.txt", ids.astype(float), t, R)
    counts, messages = read_bag(tmp_path / "team.mcap")
    assert counts[POSES_TOPIC] == counts[TF_TOPIC] == counts[DISTANCE_TOPIC] >= 1
    _, last = messages[POSES_TOPIC][-1]
    for k, p in enumerate(last.poses):
        check_pose(p.position, p.orientation, t[k], R[k])
    assert messages[DISTANCE_TOPIC][-1][1].data == pytest.approx(report["distance_to_equilibrium"], rel=1e-12)
    evo = subprocess.run(["evo_ape", "tum", str(tmp_path / "truth.txt"), str(tmp_path / "team.txt"), "--align",
                          "--save_results", str(tmp_path / "ape.zip")], capture_output=True, text=True,
                         env={**os.environ, "HOME": str(tmp_path)}, timeout=120)
    assert evo.returncode == 0, evo.stderr
    from evo.tools import file_interface

    result = file_interface.load_res_file(str(tmp_path / "ape.zip"))
    assert report["ape"]["translation_m"]["rms"] == pytest.approx(result.stats["rmse"], rel=1e-9)
