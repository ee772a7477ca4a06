"""TUM and KITTI trajectory files: round trips, every malformed line, and evo as the independent
reader and writer (``evo.tools.file_interface``) of the same poses."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from swarmpose.errors import InputError
from swarmpose.geometry import so2, so3
from swarmpose.tools.formats.trajectory import (
    ROTATION_TOLERANCE,
    read_kitti,
    read_trajectory,
    read_tum,
    write_kitti,
    write_tum,
)

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


def random_poses(seed: int, n: int, d: int = 3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    R = so3.random_rotations(rng, n) if d == 3 else so2.random_rotations(rng, n)
    return rng.normal(0.0, 10.0, (n, d)), R


@settings(max_examples=60, deadline=None, database=None)
@given(seed=st.integers(0, 2**32 - 1), stamps=arrays(np.float64, st.integers(1, 12), elements=finite))
def test_tum_round_trip(tmp_path_factory: pytest.TempPathFactory, seed: int, stamps: np.ndarray) -> None:
    t, R = random_poses(seed, len(stamps))
    path = tmp_path_factory.mktemp("tum") / "traj.txt"
    write_tum(path, stamps, t, R)
    for back in (read_tum(path), read_trajectory(path)):
        assert np.array_equal(back.stamps, stamps) and np.array_equal(back.t, t)
        assert np.abs(back.R - R).max() < 1e-15 and back.n == len(stamps)


@settings(max_examples=60, deadline=None, database=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 12))
def test_kitti_round_trip(tmp_path_factory: pytest.TempPathFactory, seed: int, n: int) -> None:
    t, R = random_poses(seed, n)
    path = tmp_path_factory.mktemp("kitti") / "poses.txt"
    write_kitti(path, t, R)
    for back in (read_kitti(path), read_trajectory(path)):
        assert np.array_equal(back.stamps, np.arange(n)) and np.array_equal(back.t, t)
        assert np.abs(back.R - R).max() < 1e-15


@pytest.mark.parametrize("writer", ["tum", "kitti"])
def test_planar_poses_are_written_at_z_zero_about_z(tmp_path: Path, writer: str) -> None:
    t, R = random_poses(3, 7, d=2)
    path = tmp_path / "planar.txt"
    if writer == "tum":
        write_tum(path, np.arange(7), t, R)
    else:
        write_kitti(path, t, R)
    back = read_trajectory(path)
    assert np.array_equal(back.t[:, :2], t) and np.array_equal(back.t[:, 2], np.zeros(7))
    assert np.abs(back.R[:, :2, :2] - R).max() < 1e-15 and np.allclose(back.R[:, 2, 2], 1.0, rtol=0, atol=1e-15)


def test_integer_stamps_are_written_as_integers(tmp_path: Path) -> None:
    path = tmp_path / "ids.txt"
    write_tum(path, np.array([3, 10]), np.zeros((2, 3)), np.broadcast_to(np.eye(3), (2, 3, 3)))
    assert path.read_text() == "3 0.0 0.0 0.0 0.0 0.0 0.0 1.0\n10 0.0 0.0 0.0 0.0 0.0 0.0 1.0\n"


def test_comments_and_blank_lines(g2o_file: Callable[..., Path]) -> None:
    path = g2o_file(["# timestamp tx ty tz qx qy qz qw", "", "1.5 1 2 3 0 0 0 2  # unnormalised", "   "])
    back = read_trajectory(path)
    assert back.stamps.tolist() == [1.5] and back.t.tolist() == [[1.0, 2.0, 3.0]]
    assert np.array_equal(back.R[0], np.eye(3))


KITTI_ROW = "1 0 0 1 0 1 0 2 0 0 1 3"
MALFORMED = {
    "neither": (["1 2 3"], read_trajectory, 1,
                "3 numbers: a trajectory line has 8 (TUM: stamp tx ty tz qx qy qz qw) or 12 (KITTI: row-major 3×4 "
                "[R|t])"),
    "TUM then KITTI": (["0 0 0 0 0 0 0 1", KITTI_ROW], read_trajectory, 2,
                       "TUM line has 12 numbers, expected 8 (stamp tx ty tz qx qy qz qw)"),
    "KITTI short": ([KITTI_ROW, "1 0 0"], read_kitti, 2, "KITTI line has 3 numbers, expected 12 (row-major 3×4 [R|t])"),
    "not a number": (["0 0 0 0 0 0 0 1", "1 0 y 0 0 0 0 1"], read_tum, 2, "TUM field 3 (ty) is not a number: 'y'"),
    "not finite": (["0 0 0 0 0 0 0 1", "1 0 0 0 0 0 nan 1"], read_tum, 2, "TUM field 7 (qz) is not finite: 'nan'"),
    "zero quaternion": (["0 0 0 0 0 0 0 1", "1 0 0 0 0 0 0 0"], read_tum, 2, "TUM quaternion has (near) zero norm"),
    "not a rotation": ([KITTI_ROW, "1 0 0 1 0 1.001 0 2 0 0 1 3"], read_kitti, 2,
                       f"KITTI rotation is not a rotation (orthonormality/det error 0.002 > {ROTATION_TOLERANCE:g})"),
    "KITTI read as TUM": ([KITTI_ROW], read_tum, 1, "TUM line has 12 numbers, expected 8 (stamp tx ty tz qx qy qz qw)"),
}


@pytest.mark.parametrize("case", list(MALFORMED), ids=list(MALFORMED))
def test_malformed_line_gives_file_line_message(g2o_file: Callable[..., Path], case: str) -> None:
    lines, reader, lineno, message = MALFORMED[case]
    path = g2o_file(lines, name="traj.txt")
    with pytest.raises(InputError) as info:
        reader(path)
    assert str(info.value) == f"{path}:{lineno}: {message}"


def test_file_level_errors(g2o_file: Callable[..., Path], tmp_path: Path) -> None:
    empty = g2o_file(["# nothing"], name="empty.txt")
    with pytest.raises(InputError, match=r"empty\.txt: no poses$"):
        read_trajectory(empty)
    with pytest.raises(InputError, match=r"missing\.txt: cannot read: No such file or directory$"):
        read_trajectory(tmp_path / "missing.txt")


def test_kitti_rotations_printed_to_seven_digits_are_projected(g2o_file: Callable[..., Path]) -> None:
    R = so3.exp(np.array([0.3, -0.2, 1.1]))
    printed = np.array([float(f"{v:.6e}") for v in R.ravel()]).reshape(3, 3)
    row = " ".join(f"{v:.6e}" for v in np.column_stack([printed, [1.0, 2.0, 3.0]]).ravel())
    back = read_kitti(g2o_file([row], name="kitti.txt"))
    assert so3.rotation_error(back.R)[0] < 1e-14 and np.abs(back.R[0] - R).max() < 1e-6


# evo as the independent reader and writer -------------------------------------------------------
def test_evo_reads_what_we_write(tmp_path: Path) -> None:
    file_interface = pytest.importorskip("evo.tools.file_interface")
    t, R = random_poses(11, 25)
    stamps = np.sort(np.random.default_rng(1).uniform(0.0, 100.0, 25))
    write_tum(tmp_path / "traj.tum", stamps, t, R)
    write_kitti(tmp_path / "poses.kitti", t, R)
    tum = file_interface.read_tum_trajectory_file(str(tmp_path / "traj.tum"))
    kitti = file_interface.read_kitti_poses_file(str(tmp_path / "poses.kitti"))
    assert np.array_equal(tum.timestamps, stamps) and np.array_equal(tum.positions_xyz, t)
    assert np.abs(np.array(tum.poses_se3)[:, :3, :3] - R).max() < 1e-15
    assert np.array_equal(kitti.positions_xyz, t) and np.array_equal(np.array(kitti.poses_se3)[:, :3, :3], R)


def test_we_read_what_evo_writes(tmp_path: Path) -> None:
    file_interface = pytest.importorskip("evo.tools.file_interface")
    from evo.core.trajectory import PosePath3D, PoseTrajectory3D

    t, R = random_poses(12, 20)
    poses = [np.block([[R[k], t[k][:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]) for k in range(20)]
    stamps = np.arange(20) * 0.1 + 1e9
    file_interface.write_tum_trajectory_file(str(tmp_path / "evo.tum"), PoseTrajectory3D(poses_se3=poses,
                                                                                        timestamps=stamps))
    file_interface.write_kitti_poses_file(str(tmp_path / "evo.kitti"), PosePath3D(poses_se3=poses))
    tum, kitti = read_trajectory(tmp_path / "evo.tum"), read_trajectory(tmp_path / "evo.kitti")
    assert np.allclose(tum.stamps, stamps, rtol=1e-15, atol=0)
    for back in (tum, kitti):
        assert np.allclose(back.t, t, rtol=1e-12, atol=1e-12) and np.abs(back.R - R).max() < 1e-12
