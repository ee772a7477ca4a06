"""evo-style alignment and APE against evo itself (``PoseTrajectory3D.align`` + ``metrics.APE``), the
closed form of an exact rigid motion, and ground-truth files associated with a pose graph by order."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmpose.errors import InputError, SwarmposeError
from swarmpose.geometry import so2, so3
from swarmpose.pgo.pipeline import solve
from swarmpose.tools.evaluation.truth import absolute_pose_error, align_positions, truth_for_graph
from swarmpose.tools.formats.trajectory import Trajectory, read_tum, write_kitti, write_tum
from tests.test_pgo_cost import random_graph

STATISTICS = {"rms": "rmse", "mean": "mean", "median": "median", "std": "std", "min": "min", "max": "max"}


def truth_and_estimate(seed: int, n: int, noise: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Random truth poses, and an estimate in another frame: ``G·truth`` plus position and rotation noise."""
    rng = np.random.default_rng(seed)
    t, R = rng.normal(0.0, 20.0, (n, 3)), so3.random_rotations(rng, n)
    G, c = so3.random_rotations(rng), rng.normal(0.0, 100.0, 3)
    est_t = t @ G.T + c + rng.normal(0.0, noise, (n, 3))
    est_R = G @ R @ so3.isotropic_noise(rng, noise, n)
    return t, R, est_t, est_R


def evo_ape(t: np.ndarray, R: np.ndarray, est_t: np.ndarray, est_R: np.ndarray) -> dict[str, dict[str, float]]:
    """evo_ape --align: translation and rotation-angle (deg) statistics."""
    from evo.core import metrics
    from evo.core.trajectory import PoseTrajectory3D

    def trajectory(t: np.ndarray, R: np.ndarray) -> PoseTrajectory3D:
        poses = [np.block([[R[k], t[k][:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]) for k in range(len(t))]
        return PoseTrajectory3D(poses_se3=poses, timestamps=np.arange(len(t), dtype=np.float64))

    ref, est = trajectory(t, R), trajectory(est_t, est_R)
    est.align(ref, correct_scale=False)
    out = {}
    for key, relation in (("translation_m", metrics.PoseRelation.translation_part),
                          ("rotation_deg", metrics.PoseRelation.rotation_angle_deg)):
        ape = metrics.APE(relation)
        ape.process_data((ref, est))
        out[key] = ape.get_all_statistics()
    return out


@settings(max_examples=60, deadline=None, database=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 60), noise=st.sampled_from([1e-3, 0.05, 0.5]))
def test_ape_is_evos(seed: int, n: int, noise: float) -> None:
    pytest.importorskip("evo")
    t, R, est_t, est_R = truth_and_estimate(seed, n, noise)
    mine = absolute_pose_error((t, R), (est_t, est_R))
    theirs = evo_ape(t, R, est_t, est_R)
    for key in ("translation_m", "rotation_deg"):
        for name, evo_name in STATISTICS.items():
            assert mine[key][name] == pytest.approx(theirs[key][evo_name], rel=0, abs=1e-9), (key, name)


def test_an_exact_rigid_motion_is_undone() -> None:
    t, R, _, _ = truth_and_estimate(4, 30, 0.0)
    G, c = so3.exp(np.array([0.4, -1.2, 2.0])), np.array([10.0, -3.0, 7.5])
    R_a, t_a = align_positions(t, (t - c) @ G)  # estimate = Gᵀ(truth − c): R_a = G, t_a = c
    assert np.abs(R_a - G).max() < 1e-13 and np.abs(t_a - c).max() < 1e-11
    errors = absolute_pose_error(Trajectory(np.arange(30.0), t, R), ((t - c) @ G, G.T @ R))
    assert errors["translation_m"]["max"] < 1e-11 and errors["rotation_deg"]["max"] < 1e-10


def test_planar_ape_is_the_3d_ape_of_the_embedded_poses() -> None:
    rng = np.random.default_rng(6)
    t, yaw = rng.normal(0.0, 5.0, (40, 2)), rng.uniform(-3, 3, 40)
    est_t = t @ so2.exp(0.7).T + [3.0, -1.0] + rng.normal(0.0, 0.1, (40, 2))
    est_yaw = yaw + 0.7 + rng.normal(0.0, 0.05, 40)
    planar = absolute_pose_error((t, so2.exp(yaw)), (est_t, so2.exp(est_yaw)))

    def embed(t: np.ndarray, yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.column_stack([t, np.zeros(len(t))]), so3.exp(np.column_stack([np.zeros((len(t), 2)), yaw]))

    spatial = absolute_pose_error(embed(t, yaw), embed(est_t, est_yaw))
    for key in ("translation_m", "rotation_deg"):
        for name in STATISTICS:
            assert planar[key][name] == pytest.approx(spatial[key][name], rel=1e-9, abs=1e-12)


def test_degenerate_positions_have_no_alignment() -> None:
    line = np.column_stack([np.arange(5.0), np.zeros(5), np.zeros(5)])
    with pytest.raises(SwarmposeError, match="degenerate"):
        align_positions(line, line)
    with pytest.raises(SwarmposeError, match="the estimate has 4 poses and the truth 5"):
        absolute_pose_error((line, np.broadcast_to(np.eye(3), (5, 3, 3))), (line[:4], np.broadcast_to(np.eye(3),
                                                                                                     (4, 3, 3))))


# A truth file for a graph -------------------------------------------------------------------------
def test_truth_for_a_3d_graph_and_the_error_of_its_solution(tmp_path: Path) -> None:
    graph, t_true, R_true = random_graph(np.random.default_rng(9), n=30, loops=30, rot_std=0.02, trans_std=0.05)
    write_kitti(tmp_path / "truth.kitti", t_true, R_true)
    truth = truth_for_graph(tmp_path / "truth.kitti", graph)
    t, R = truth.t, truth.R
    assert np.array_equal(t, t_true) and np.abs(R - R_true).max() < 1e-15
    solution = solve(graph)
    errors = absolute_pose_error((t, R), (solution.t, solution.R))
    assert 0.0 < errors["translation_m"]["rms"] < 0.5 and 0.0 < errors["rotation_deg"]["rms"] < 5.0
    pytest.importorskip("evo")
    write_tum(tmp_path / "estimate.tum", np.arange(graph.n), solution.t, solution.R)
    estimate = read_tum(tmp_path / "estimate.tum")
    theirs = evo_ape(t, R, estimate.t, estimate.R)
    assert errors["translation_m"]["rms"] == pytest.approx(theirs["translation_m"]["rmse"], rel=0, abs=1e-9)
    assert errors["rotation_deg"]["rms"] == pytest.approx(theirs["rotation_deg"]["rmse"], rel=0, abs=1e-9)


def test_truth_for_a_2d_graph_keeps_x_y_and_yaw(tmp_path: Path) -> None:
    graph, t_true, R_true = random_graph(np.random.default_rng(10), n=12, loops=5, d=2)
    rng = np.random.default_rng(0)
    R3 = so3.from_roll_pitch_yaw(np.column_stack([rng.normal(0, 0.1, (12, 2)), so2.log(R_true)]))  # R_z R_y R_x
    t3 = np.column_stack([t_true, rng.normal(0, 1, 12)])
    write_tum(tmp_path / "truth.tum", np.arange(12.0), t3, R3)
    truth = truth_for_graph(tmp_path / "truth.tum", graph)
    t, R = truth.t, truth.R
    assert np.array_equal(t, t_true) and t.shape == (12, 2)
    yaw = np.arctan2(R3[:, 1, 0], R3[:, 0, 0])
    assert np.abs(so2.log(R) - yaw).max() < 1e-14 and np.abs(so2.log(R) - so2.log(R_true)).max() < 1e-14


def test_a_truth_file_with_another_count_is_one_line(tmp_path: Path, g2o_file: Callable[..., Path]) -> None:
    graph, t_true, R_true = random_graph(np.random.default_rng(11), n=8, loops=2)
    write_tum(tmp_path / "short.tum", np.arange(7), t_true[:7], R_true[:7])
    with pytest.raises(InputError) as info:
        truth_for_graph(tmp_path / "short.tum", graph)
    assert str(info.value) == (f"{tmp_path / 'short.tum'}: 7 poses for 8: a truth file's poses are matched by id "
                               "(stamps that are the pose ids) or else by order (as many poses, in id order)")
