"""TORO pose graphs (VERTEX2/EDGE2, VERTEX3/EDGE3) read into the same PoseGraph as g2o files.

GTSAM's own reader (``gtsam/slam/dataset.cpp``) is the independent oracle of the field orders and
rotation conventions: ``load2D(…, NoiseFormatTORO)`` for EDGE2 (``gtsam.readG2o`` takes every 2-D
edge's entries in g2o's order), ``readG2o(…, True)`` for EDGE3 and EDGE_SE3:QUAT.  What GTSAM
then does with the entries is its own business, and differs from g2o's meaning, so the
comparisons state the relation: EDGE2 and EDGE_SE2 — the same 3×3 ``[x y θ]`` matrix; EDGE3 —
GTSAM keeps the 21 entries as they are, swarmpose doubles the rotation rows/columns (Euler angles
≈ ω = 2·quaternion vector); EDGE_SE3:QUAT — GTSAM swaps the blocks into its ``[rotation,
translation]`` order and keeps the values.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from swarmpose.errors import InputError
from swarmpose.geometry import so2, so3
from swarmpose.pgo.pipeline import solve
from swarmpose.problem.graph import PoseGraph
from swarmpose.tools.formats.g2o import read_g2o, write_g2o
from swarmpose.tools.formats.information import EULER_SCALE
from swarmpose.tools.formats.tags import OTHER_ELEMENTS

SCALE = np.outer(EULER_SCALE, EULER_SCALE)  # g2o-order information = SCALE * TORO 3-D entries


def _fmt(values: np.ndarray) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def random_toro(rng: np.random.Generator, d: int, n: int, loops: int) -> dict[str, np.ndarray]:
    """A chain with loop closures, random ids, poses, measurements and positive-definite information
    (g2o order; TORO's 3-D entries are quarters and halves of it, exact in binary)."""
    i = np.concatenate([np.arange(n - 1), rng.integers(0, n, loops)])
    j = np.concatenate([np.arange(1, n), rng.integers(0, n, loops)])
    keep = i != j
    i, j = i[keep], j[keep]
    m, b = len(i), 3 * (d - 1)
    A = rng.normal(size=(m, b, b))
    info = A @ np.swapaxes(A, 1, 2) + b * np.eye(b)
    r = 3 if d == 3 else 1
    return {"ids": np.sort(rng.choice(10 * n, n, replace=False)), "i": i, "j": j,
            "vt": rng.normal(0, 5, (n, d)), "vrot": rng.uniform(-3, 3, (n, r)),
            "et": rng.normal(0, 2, (m, d)), "erot": rng.uniform(-3, 3, (m, r)), "info": info}


def toro_lines(g: dict[str, np.ndarray]) -> list[str]:
    """The TORO text of :func:`random_toro`'s graph: information in TORO's order and units."""
    d = g["vt"].shape[1]
    ids = g["ids"]
    if d == 3:
        vertices = [f"VERTEX3 {ids[k]} {_fmt(g['vt'][k])} {_fmt(g['vrot'][k])}" for k in range(len(ids))]
        rows, cols = np.triu_indices(6)
        flat = (g["info"] / SCALE)[:, rows, cols]
    else:
        vertices = [f"VERTEX2 {ids[k]} {_fmt(g['vt'][k])} {_fmt(g['vrot'][k])}" for k in range(len(ids))]
        M = g["info"]
        flat = np.stack([M[:, 0, 0], M[:, 0, 1], M[:, 1, 1], M[:, 2, 2], M[:, 0, 2], M[:, 1, 2]], axis=1)
    tag = "EDGE3" if d == 3 else "EDGE2"
    edges = [f"{tag} {ids[g['i'][k]]} {ids[g['j'][k]]} {_fmt(g['et'][k])} {_fmt(g['erot'][k])} {_fmt(flat[k])}"
             for k in range(len(g["i"]))]
    return ["# a TORO graph", *vertices, *edges]


def rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """R_z(yaw)·R_y(pitch)·R_x(roll) by scipy (intrinsic Z-Y'-X'')."""
    return Rotation.from_euler("ZYX", np.asarray(rpy)[..., ::-1]).as_matrix()


def assert_reads_back(g: dict[str, np.ndarray], path: Path) -> None:
    graph = read_g2o(path)
    d = g["vt"].shape[1]
    assert (graph.dimension, graph.n, graph.m) == (d, len(g["ids"]), len(g["i"]))
    assert np.array_equal(np.arange(graph.n) if graph.ids is None else graph.ids, g["ids"])  # None: 0..n-1
    assert np.array_equal(graph.i, g["i"]) and np.array_equal(graph.j, g["j"])
    assert graph.initial_t is not None and graph.initial_R is not None and graph.information is not None
    assert np.array_equal(graph.t, g["et"]) and np.array_equal(graph.initial_t, g["vt"])
    assert np.array_equal(graph.information, g["info"])
    if d == 3:
        assert np.abs(graph.R - rpy_matrix(g["erot"])).max() < 1e-15
        assert np.abs(graph.initial_R - rpy_matrix(g["vrot"])).max() < 1e-15
    else:
        assert np.array_equal(graph.R, so2.exp(g["erot"][:, 0]))
        assert np.array_equal(graph.initial_R, so2.exp(g["vrot"][:, 0]))
    assert graph.lines is not None and graph.lines.tolist() == list(range(len(g["ids"]) + 2, len(toro_lines(g)) + 1))


@settings(max_examples=60, deadline=None, database=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.sampled_from([2, 3]), n=st.integers(2, 9), loops=st.integers(0, 6))
def test_toro_files_read_back_what_was_written(tmp_path_factory: pytest.TempPathFactory, seed: int, d: int, n: int,
                                               loops: int) -> None:
    g = random_toro(np.random.default_rng(seed), d, n, loops)
    path = tmp_path_factory.mktemp("toro") / "graph.graph"
    path.write_text("\n".join(toro_lines(g)) + "\n")
    assert_reads_back(g, path)


@settings(max_examples=60, deadline=None, database=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.sampled_from([2, 3]))
def test_a_toro_graph_and_its_g2o_translation_are_the_same_graph(tmp_path_factory: pytest.TempPathFactory, seed: int,
                                                                 d: int) -> None:
    folder = tmp_path_factory.mktemp("both")
    g = random_toro(np.random.default_rng(seed), d, 6, 4)
    (folder / "graph.graph").write_text("\n".join(toro_lines(g)) + "\n")
    toro = read_g2o(folder / "graph.graph")
    write_g2o(folder / "graph.g2o", toro)
    g2o = read_g2o(folder / "graph.g2o")
    assert toro.information is not None and g2o.information is not None
    assert np.array_equal(g2o.information, toro.information)
    assert np.array_equal(g2o.kappa, toro.kappa) and np.array_equal(g2o.tau, toro.tau)
    assert np.array_equal(g2o.t, toro.t) and np.abs(g2o.R - toro.R).max() < 1e-15
    assert g2o.initial_R is not None and toro.initial_R is not None
    assert np.abs(g2o.initial_R - toro.initial_R).max() < 1e-15


def test_roll_pitch_yaw_is_gtsams_ypr() -> None:
    gtsam = pytest.importorskip("gtsam")
    rpy = np.random.default_rng(0).uniform(-4, 4, (50, 3))
    expected = np.array([gtsam.Rot3.Ypr(y, p, r).matrix() for r, p, y in rpy])
    assert np.abs(so3.from_roll_pitch_yaw(rpy) - expected).max() < 1e-15
    assert np.all(so3.rotation_error(so3.from_roll_pitch_yaw(rpy)) < 1e-15)


# GTSAM as the oracle ---------------------------------------------------------------------------
def _gtsam_edges(factors: Any, count: int) -> list[tuple[tuple[int, int], Any, np.ndarray]]:
    """(keys, measured, information) of GTSAM's factors (information = RᵀR of the noise model)."""
    out = []
    for k in range(count):
        f = factors.at(k)
        R = f.noiseModel().R()
        out.append(((int(f.keys()[0]), int(f.keys()[1])), f.measured(), R.T @ R))
    return out


@pytest.mark.parametrize("seed", range(4))
def test_toro_2d_against_gtsam_load2d_toro_format(tmp_path: Path, seed: int) -> None:
    gtsam = pytest.importorskip("gtsam")
    g = random_toro(np.random.default_rng(seed), 2, 8, 5)
    path = tmp_path / "graph.graph"
    path.write_text("\n".join(toro_lines(g)[1:]) + "\n")  # no comment: GTSAM 4.3's load2D then finds no edges
    graph = read_g2o(path)
    assert graph.ids is not None and graph.information is not None
    factors, values = gtsam.load2D(str(path), None, 0, False, False, gtsam.NoiseFormat.NoiseFormatTORO)
    for k, ((a, b), pose, info) in enumerate(_gtsam_edges(factors, graph.m)):
        assert (a, b) == (graph.ids[graph.i[k]], graph.ids[graph.j[k]])
        assert [pose.x(), pose.y()] == graph.t[k].tolist() and pose.theta() == pytest.approx(so2.log(graph.R[k]))
        assert np.allclose(info, graph.information[k], rtol=1e-12, atol=0)
    assert graph.initial_t is not None and graph.initial_R is not None
    for k, key in enumerate(graph.ids):
        pose = values.atPose2(int(key))
        assert [pose.x(), pose.y()] == graph.initial_t[k].tolist()
        assert pose.theta() == pytest.approx(so2.log(graph.initial_R[k]))


def write_as_g2o(g: dict[str, np.ndarray], path: Path) -> None:
    """The same random graph as a g2o file (quaternions of the Euler rotations)."""
    d, m = g["vt"].shape[1], len(g["i"])
    rot = rpy_matrix if d == 3 else (lambda x: so2.exp(x[:, 0]))
    graph = PoseGraph(d, len(g["ids"]), g["i"], g["j"], g["et"], rot(g["erot"]), np.ones(m), np.ones(m),
                      information=g["info"], initial_t=g["vt"], initial_R=rot(g["vrot"]), ids=g["ids"])
    write_g2o(path, graph)


@pytest.mark.parametrize(("d", "form"), [(3, "toro"), (3, "g2o"), (2, "g2o")])
@pytest.mark.parametrize("seed", range(3))
def test_against_gtsam_read_g2o(tmp_path: Path, d: int, form: str, seed: int) -> None:
    gtsam = pytest.importorskip("gtsam")
    g = random_toro(np.random.default_rng(10 + seed), d, 8, 5)
    path = tmp_path / "graph.txt"
    if form == "toro":
        path.write_text("\n".join(toro_lines(g)) + "\n")
    else:
        write_as_g2o(g, path)
    graph = read_g2o(path)
    assert graph.ids is not None and graph.information is not None
    assert graph.initial_t is not None and graph.initial_R is not None
    factors, values = gtsam.readG2o(str(path), d == 3)
    swap = np.r_[3:6, 0:3]  # GTSAM's Pose3 tangent order: rotation, then translation
    for k, ((a, b), pose, info) in enumerate(_gtsam_edges(factors, graph.m)):
        assert (a, b) == (graph.ids[graph.i[k]], graph.ids[graph.j[k]])
        if d == 3:
            assert np.array_equal(pose.translation(), graph.t[k])
            assert np.abs(pose.rotation().matrix() - graph.R[k]).max() < 1e-15
            expected = SCALE * info if form == "toro" else info[np.ix_(swap, swap)]
        else:
            assert [pose.x(), pose.y()] == graph.t[k].tolist() and pose.theta() == pytest.approx(so2.log(graph.R[k]))
            expected = info
        assert np.allclose(expected, graph.information[k], rtol=1e-12, atol=0)
    for k, key in enumerate(graph.ids):
        if d == 3:
            pose = values.atPose3(int(key))
            assert np.array_equal(pose.translation(), graph.initial_t[k])
            assert np.abs(pose.rotation().matrix() - graph.initial_R[k]).max() < 1e-15
        else:
            pose = values.atPose2(int(key))
            assert [pose.x(), pose.y()] == graph.initial_t[k].tolist()


def test_a_toro_file_solves_like_its_g2o_translation(tmp_path: Path,
                                                     run_cli: Callable[..., tuple[int, str, str]]) -> None:
    g = random_toro(np.random.default_rng(5), 3, 30, 20)
    toro = tmp_path / "graph.graph"
    toro.write_text("\n".join(toro_lines(g)) + "\n")
    graph = read_g2o(toro)
    write_g2o(tmp_path / "graph.g2o", graph)
    a, b = solve(graph), solve(read_g2o(tmp_path / "graph.g2o"))
    assert a.cost.total == pytest.approx(b.cost.total, rel=1e-9) and a.cost.total < a.initial_cost.total
    code, out, err = run_cli("solve", toro)
    assert code == 0, err
    assert f"n={graph.n}, m={graph.m}" in out


# Malformed TORO lines, mixed families, tags of other elements -----------------------------------
EYE21 = "1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1"
V3 = ["VERTEX3 0 0 0 0 0 0 0", "VERTEX3 1 1 0 0 0 0 0"]
E3 = f"EDGE3 0 1 1 0 0 0 0 0 {EYE21}"
V2 = ["VERTEX2 0 0 0 0", "VERTEX2 1 1 0 0"]
E2 = "EDGE2 0 1 1 0 0 1 0 1 1 0 0"
ALL = "VERTEX_SE3:QUAT, EDGE_SE3:QUAT, VERTEX_SE2, EDGE_SE2, VERTEX3, EDGE3, VERTEX2, EDGE2, FIX"
MALFORMED = {
    "EDGE3 field count": (V3 + [E3 + " 1"], 3, "EDGE3 has 30 fields, expected 29"),
    "VERTEX3 field count": (["VERTEX3 0 0 0 0 0 0", E3], 1, "VERTEX3 has 6 fields, expected 7"),
    "EDGE2 field count": (V2 + ["EDGE2 0 1 1 0 0 1 0 1 1 0"], 3, "EDGE2 has 10 fields, expected 11"),
    "EDGE3 non-numeric roll": (V3 + [E3.replace("1 0 0 0 0 0 1", "1 0 0 x 0 0 1", 1)], 3,
                               "EDGE3 field 6 (roll) is not a number: 'x'"),
    "EDGE2 info in g2o order": (V2 + ["EDGE2 0 1 1 0 0 1 0 0 1 0 1"], 3,
                                "EDGE2 translation information block I_tt is singular: no SE-Sync weight "
                                "τ = 2/tr(I_tt⁻¹) (EDGE2 information is read in TORO's order I11 I12 I22 I33 I13 I23)"),
    "EDGE3 zero rotation information": (V3 + [E3[: -len(EYE21)] + EYE21[:-5] + "0 0 0"], 3,
                                        "EDGE3 rotation information block I_RR is singular: no SE-Sync weight "
                                        "κ = 3/(2·tr(I_RR⁻¹))"),
    "g2o vertex in a TORO file": (V2 + ["VERTEX_SE2 2 0 0 0", E2], 3,
                                  "VERTEX_SE2 is a g2o tag but line 1 is TORO (VERTEX2): a file is either g2o or "
                                  "TORO, their information orders differ"),
    "TORO edge in a g2o file": (["VERTEX_SE2 0 0 0 0", "VERTEX_SE2 1 1 0 0", E2], 3,
                                "EDGE2 is a TORO tag but line 1 is g2o (VERTEX_SE2): a file is either g2o or "
                                "TORO, their information orders differ"),
    "2-D TORO in 3-D TORO": (V3 + [E2], 3, "EDGE2 mixes 2-D with 3-D lines"),
    "undeclared TORO vertex": (V3 + [E3.replace("EDGE3 0 1", "EDGE3 0 7")], 3, "EDGE3 refers to undeclared vertex 7"),
    "prior": (V3 + [E3, "EDGE_SE3_PRIOR 0 0 0 0 0 0 0 0 1"], 4,
              f"EDGE_SE3_PRIOR is a prior on one vertex, not a pose-graph element: swarmpose reads pose graphs "
              f"only ({ALL})"),
}


@pytest.mark.parametrize("case", list(MALFORMED), ids=list(MALFORMED))
def test_malformed_toro_line_gives_file_line_message(g2o_file: Callable[..., Path], case: str) -> None:
    lines, lineno, message = MALFORMED[case]
    path = g2o_file(lines, name="bad.graph")
    with pytest.raises(InputError) as info:
        read_g2o(path)
    assert str(info.value) == f"{path}:{lineno}: {message}"


@pytest.mark.parametrize("tag", sorted(OTHER_ELEMENTS))
def test_every_other_element_is_named_with_its_line(g2o_file: Callable[..., Path], tag: str) -> None:
    path = g2o_file(["VERTEX_SE2 0 0 0 0", "", f"{tag} 0 1 2 3"])
    with pytest.raises(InputError) as info:
        read_g2o(path)
    assert str(info.value) == (f"{path}:3: {tag} is {OTHER_ELEMENTS[tag]}, not a pose-graph element: swarmpose reads "
                               f"pose graphs only ({ALL})")


def test_other_elements_are_reported_by_the_cli_on_one_line(g2o_file: Callable[..., Path],
                                                            run_cli: Callable[..., tuple[int, str, str]]) -> None:
    path = g2o_file(["VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1", "VERTEX_TRACKXYZ 1 1 2 3"])
    code, out, err = run_cli("solve", path)
    assert code == 1 and out == ""
    assert err == (f"swarmpose solve: error: {path}:2: VERTEX_TRACKXYZ is a landmark vertex, not a pose-graph "
                   f"element: swarmpose reads pose graphs only ({ALL})\n")
