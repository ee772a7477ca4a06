"""g2o reading and writing: round trips, FIX and comment lines, every malformed line, the
CLI's one-line errors, and the shared benchmark files (sizes and SE-Sync costs)."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from swarmpose.errors import InputError
from swarmpose.geometry import so2, so3
from swarmpose.problem.graph import PoseGraph
from swarmpose.tools.formats.g2o import read_g2o, write_g2o

# Information 6×6 identity as 21 upper-triangular entries, and a full positive-definite one.
EYE21 = "1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1"
FULL21 = "10 0.1 0.2 0.01 0.02 0.03 20 0.3 0.04 0.05 0.06 30 0.07 0.08 0.09 400 1.5 2.5 500 3.5 600"
V0 = "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1"
V1 = "VERTEX_SE3:QUAT 1 1 0 0 0 0 0 1"
E01 = f"EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 {EYE21}"


def upper21(diagonal: list[float]) -> str:
    """The 21 upper-triangular entries of a diagonal 6×6 information matrix."""
    return " ".join(repr(float(v)) for v in np.diag(diagonal)[np.triu_indices(6)])


def assert_same_graph(a: PoseGraph, b: PoseGraph) -> None:
    """Every field equal, arrays bit for bit; not ``lines`` (where the edges were in their file)."""
    for f in dataclasses.fields(PoseGraph):
        if f.name == "lines":
            continue
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            assert x is not None and y is not None, f.name
            assert x.shape == y.shape and np.array_equal(x, y), f"{f.name} differs"
        else:
            assert x == y, f.name


# Round trips ------------------------------------------------------------------------------------
THREE_D = [
    "# a 3-D graph with non-contiguous ids, unnormalised and negative-qw quaternions",
    "VERTEX_SE3:QUAT 10 0.1 -2.5 3e-3 0.1 0.2 0.3 0.9",
    "VERTEX_SE3:QUAT 20 1 2 3 0.5 -0.5 0.5 -0.5",
    "VERTEX_SE3:QUAT 30 -1.25 0 7.125 0 0 0.7 0.7",
    "",
    f"EDGE_SE3:QUAT 10 20 1.1 2.2 3.3 0.01 0.02 0.03 2.0 {FULL21}",
    f"EDGE_SE3:QUAT 20 30 -0.3 0.1 0.0 0 0 -1 0 {EYE21}",
    f"EDGE_SE3:QUAT 20 30 -0.31 0.11 0.01 0 0 -1 1e-3 {FULL21}",
    f"EDGE_SE3:QUAT 30 10 5 5 5 0.3 0.3 0.3 0.3 {EYE21}",
    "FIX 10",
]
TWO_D = [
    "VERTEX_SE2 0 0 0 0",
    "VERTEX_SE2 1 1.5 -0.25 4.0",
    "VERTEX_SE2 2 0.1 0.2 -3.5",
    "EDGE_SE2 0 1 1.5 -0.25 4.0 10 0.5 0.1 20 0.2 30",
    "EDGE_SE2 1 2 0.3 0.1 -7.0 44.721 0 0 44.721 0 44.721",
    "EDGE_SE2 1 2 0.3 0.1 3.141592653589793 1 0 0 1 0 1",
    "EDGE_SE2 2 0 0.3 0.1 1e-17 1 0 0 1 0 1",
    "FIX 0 2",
]


@pytest.mark.parametrize("lines", [THREE_D, TWO_D], ids=["3-D", "2-D"])
def test_round_trip_read_write_read_is_exact(g2o_file, tmp_path, lines):
    first = read_g2o(g2o_file(lines))
    out = tmp_path / "written.g2o"
    write_g2o(out, first)
    second = read_g2o(out)
    assert_same_graph(first, second)
    again = tmp_path / "again.g2o"
    write_g2o(again, second)
    assert again.read_text() == out.read_text()


def test_three_d_reading_values(g2o_file):
    g = read_g2o(g2o_file(THREE_D))
    assert (g.dimension, g.n, g.m) == (3, 3, 4)
    assert g.ids is not None and g.information is not None
    assert g.ids.tolist() == [10, 20, 30]
    assert g.i.tolist() == [0, 1, 1, 2] and g.j.tolist() == [1, 2, 2, 0]
    assert g.fixed == (0,)
    assert np.array_equal(g.t[0], [1.1, 2.2, 3.3])
    q = np.array([0.01, 0.02, 0.03, 2.0])
    assert np.allclose(g.R[0], so3.from_quaternion(q / np.linalg.norm(q)), atol=1e-15)
    assert np.all(so3.rotation_error(g.R) < 1e-14)
    info = g.information[0]
    assert np.array_equal(info, info.T) and info[0, 1] == 0.1 and info[3, 5] == 2.5 and info[5, 5] == 600
    # SE-Sync weights: τ = 3/tr(I_tt⁻¹), κ = 3/(2·tr(I_RR⁻¹)), cross blocks ignored
    assert g.tau[0] == pytest.approx(3 / np.trace(np.linalg.inv(info[:3, :3])), rel=1e-14)
    assert g.kappa[0] == pytest.approx(3 / (2 * np.trace(np.linalg.inv(info[3:, 3:]))), rel=1e-14)
    assert g.tau[1] == 1.0 and g.kappa[1] == 0.5


def test_two_d_reading_values(g2o_file):
    g = read_g2o(g2o_file(TWO_D))
    assert (g.dimension, g.n, g.m) == (2, 3, 4)
    assert g.ids is None and g.fixed == (0, 2)
    assert np.allclose(g.R[0], so2.exp(4.0), atol=0) and g.R.shape == (4, 2, 2)
    assert np.array_equal(g.t[1], [0.3, 0.1])
    # τ = 2/tr(I_tt⁻¹), κ = I_θθ
    assert g.tau[0] == pytest.approx(2 / np.trace(np.linalg.inv([[10, 0.5], [0.5, 20]])), rel=1e-14)
    assert g.kappa[0] == 30.0 and g.kappa[1] == 44.721 and g.tau[1] == pytest.approx(44.721, rel=1e-14)
    assert g.initial_t is not None and g.initial_R is not None
    assert np.allclose(g.initial_t[1], [1.5, -0.25]) and np.allclose(so2.log(g.initial_R[2]), -3.5 + 2 * math.pi)


def test_writing_a_generated_graph_round_trips(tmp_path):
    rng = np.random.default_rng(0)
    m, n = 6, 4
    g = PoseGraph(dimension=3, n=n, i=np.array([0, 1, 2, 3, 0, 1]), j=np.array([1, 2, 3, 0, 2, 3]),
                  t=rng.normal(size=(m, 3)), R=so3.random_rotations(rng, m), kappa=np.ones(m), tau=np.ones(m),
                  initial_t=rng.normal(size=(n, 3)), initial_R=so3.random_rotations(rng, n))
    out = tmp_path / "gen.g2o"
    write_g2o(out, g)
    back = read_g2o(out)
    assert back.initial_t is not None and back.initial_R is not None and back.information is not None
    assert g.initial_t is not None and g.initial_R is not None
    assert np.array_equal(back.t, g.t) and np.array_equal(back.initial_t, g.initial_t)
    assert np.abs(back.R - g.R).max() < 1e-15 and np.abs(back.initial_R - g.initial_R).max() < 1e-15
    # no information: the isotropic one of κ = τ = 1, diag(τ·I, 2κ·I), which reads back as κ = τ = 1
    assert np.array_equal(back.information, np.broadcast_to(np.diag([1.0, 1, 1, 2, 2, 2]), (m, 6, 6)))
    assert np.array_equal(back.kappa, g.kappa) and np.array_equal(back.tau, g.tau)
    again = tmp_path / "again.g2o"
    write_g2o(again, back)
    assert again.read_text() == out.read_text()


def test_writing_other_vertex_poses_uses_them(g2o_file, tmp_path):
    g = read_g2o(g2o_file(THREE_D))
    R = so3.exp(np.array([[0.1, 0, 0], [0, 0.2, 0], [0, 0, 0.3]]))
    t = np.arange(9.0).reshape(3, 3)
    out = tmp_path / "moved.g2o"
    write_g2o(out, g, t=t, R=R)
    back = read_g2o(out)
    assert back.initial_t is not None and back.initial_R is not None
    assert np.array_equal(back.initial_t, t) and np.abs(back.initial_R - R).max() < 1e-15
    assert np.array_equal(back.R, g.R)  # edges untouched


def test_comments_blank_lines_and_whitespace_are_ignored(g2o_file):
    plain = read_g2o(g2o_file([V0, V1, E01], name="plain.g2o"))
    noisy = read_g2o(g2o_file(
        ["# header comment", "", "   ", f"\t{V0}   ", "#VERTEX_SE3:QUAT 7 0 0 0 0 0 0 1",
         f"{V1}  # trailing comment", "", E01.replace(" ", "\t", 3), "# the end"],
        name="noisy.g2o",
    ))
    assert_same_graph(plain, noisy)


def test_edges_without_vertices_use_the_edge_ids(g2o_file):
    g = read_g2o(g2o_file([f"EDGE_SE3:QUAT 3 8 1 0 0 0 0 0 1 {EYE21}", f"EDGE_SE3:QUAT 8 5 1 0 0 0 0 0 1 {EYE21}"]))
    assert g.ids is not None
    assert g.n == 3 and g.ids.tolist() == [3, 5, 8]
    assert g.i.tolist() == [0, 2] and g.j.tolist() == [2, 1]
    assert g.initial_t is None and g.initial_R is None


def test_fix_lines(g2o_file):
    g = read_g2o(g2o_file([V0, V1, E01, "FIX 1", "FIX 0 1"]))
    assert g.fixed == (0, 1)


# Malformed lines --------------------------------------------------------------------------------
# (lines, line number, message): the error must be exactly "FILE:LINE: message".
HEAD = ["# comment line", "", V0, V1]  # the bad line is line 5 unless stated
MALFORMED = {
    "edge field count": (HEAD + [E01 + " 7"], 5, "EDGE_SE3:QUAT has 31 fields, expected 30"),
    "vertex field count": (["VERTEX_SE3:QUAT 0 0 0 0 0 0 1", V1, E01], 1, "VERTEX_SE3:QUAT has 7 fields, expected 8"),
    "se2 field count": (["EDGE_SE2 0 1 1 0 0 1 0 0 1 0"], 1, "EDGE_SE2 has 10 fields, expected 11"),
    "non-numeric": (HEAD + [E01.replace("0 1 1 0 0", "0 1 1 abc 0", 1)], 5,
                    "EDGE_SE3:QUAT field 4 (y) is not a number: 'abc'"),
    "non-numeric vertex": (["VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1", "VERTEX_SE3:QUAT 1 1 0 0 0 0 0 one", E01], 2,
                           "VERTEX_SE3:QUAT field 8 (qw) is not a number: 'one'"),
    "NaN": (HEAD + [E01.replace("0 1 1 0 0", "0 1 1 nan 0", 1)], 5, "EDGE_SE3:QUAT field 4 (y) is not finite: 'nan'"),
    "Inf in information": (HEAD + [f"EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 inf {EYE21[2:]}"], 5,
                           "EDGE_SE3:QUAT field 10 (I11) is not finite: 'inf'"),
    "-Inf translation": (HEAD + [E01, E01.replace("0 1 1 0", "0 1 -inf 0", 1)], 6,
                         "EDGE_SE3:QUAT field 3 (x) is not finite: '-inf'"),
    "unknown tag": (HEAD + ["VERTEX_FOO 2 0 0"], 5,
                    "unknown tag 'VERTEX_FOO' (supported: VERTEX_SE3:QUAT, EDGE_SE3:QUAT, VERTEX_SE2, EDGE_SE2, "
                    "VERTEX3, EDGE3, VERTEX2, EDGE2, FIX)"),
    "landmark vertex": (HEAD + ["VERTEX_XY 2 0 0"], 5,
                        "VERTEX_XY is a landmark vertex, not a pose-graph element: swarmpose reads pose graphs only "
                        "(VERTEX_SE3:QUAT, EDGE_SE3:QUAT, VERTEX_SE2, EDGE_SE2, VERTEX3, EDGE3, VERTEX2, EDGE2, FIX)"),
    "undeclared vertex": (HEAD + [E01, E01.replace("0 1 1", "1 2 1", 1)], 6,
                          "EDGE_SE3:QUAT refers to undeclared vertex 2"),
    "no positive κ": (HEAD + [E01[: -len(EYE21)] + EYE21[:-1] + "-0.4"], 5,
                      "EDGE_SE3:QUAT rotation information gives no positive finite SE-Sync weight "
                      "κ = 3/(2·tr(I_RR⁻¹)) (tr(I_RR⁻¹) = -0.5)"),
    "singular I_tt": (HEAD + [E01, E01[: -len(EYE21)] + upper21([1, 1, 0, 1, 1, 1])], 6,
                      "EDGE_SE3:QUAT translation information block I_tt is singular: no SE-Sync weight "
                      "τ = 3/tr(I_tt⁻¹)"),
    "no positive τ": (HEAD + [E01[: -len(EYE21)] + upper21([1, 1, -0.25, 1, 1, 1])], 5,
                      "EDGE_SE3:QUAT translation information gives no positive finite SE-Sync weight "
                      "τ = 3/tr(I_tt⁻¹) (tr(I_tt⁻¹) = -2)"),
    "zero κ 2-D": (["EDGE_SE2 0 1 1 0 0 1 0 0 1 0 0"], 1,
                   "EDGE_SE2 rotation information gives no positive finite SE-Sync weight κ = I_θθ (I_θθ = 0)"),
    "singular I_tt 2-D": (["EDGE_SE2 0 1 1 0 0 1 1 0 1 0 1"], 1,
                          "EDGE_SE2 translation information block I_tt is singular: no SE-Sync weight "
                          "τ = 2/tr(I_tt⁻¹)"),
    "self-loop": (HEAD + [E01, E01.replace("0 1 1", "1 1 1", 1)], 6, "EDGE_SE3:QUAT is a self-loop on vertex 1"),
    "duplicate vertex": (HEAD + ["VERTEX_SE3:QUAT 0 5 5 5 0 0 0 1", E01], 5, "duplicate vertex id 0"),
    "zero edge quaternion": (HEAD + [E01.replace("0 0 0 1 1", "0 0 0 0 1", 1)], 5,
                             "EDGE_SE3:QUAT quaternion has (near) zero norm"),
    "zero vertex quaternion": ([V0, "VERTEX_SE3:QUAT 1 1 0 0 0 0 0 0", E01], 2,
                               "VERTEX_SE3:QUAT quaternion has (near) zero norm"),
    "mixed 2-D in 3-D": (HEAD + ["VERTEX_SE2 2 0 0 0"], 5, "VERTEX_SE2 mixes 2-D with 3-D lines"),
    "mixed 3-D in 2-D": (["VERTEX_SE2 0 0 0 0", "VERTEX_SE2 1 0 0 0", "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1", E01], 4,
                         "EDGE_SE3:QUAT mixes 3-D with 2-D lines"),
    "fractional id": (HEAD + [E01.replace("0 1 1", "0 1.5 1", 1)], 5,
                      "EDGE_SE3:QUAT vertex id must be a non-negative integer, got 1.5"),
    "negative vertex id": (["VERTEX_SE3:QUAT -1 0 0 0 0 0 0 1", V1, E01], 1,
                           "VERTEX_SE3:QUAT id must be a non-negative integer, got -1"),
    "FIX unknown vertex": (HEAD + [E01, "FIX 0 9"], 6, "FIX refers to unknown vertex 9"),
    "FIX non-integer": (HEAD + [E01, "FIX x"], 6, "FIX vertex id is not a non-negative integer: 'x'"),
    "FIX empty": (HEAD + [E01, "FIX"], 6, "FIX needs at least one vertex id"),
}


def test_an_indefinite_matrix_with_positive_weights_reads(g2o_file):
    """I_RR = diag(1, 1, −1): not positive definite, but tr(I_RR⁻¹) = 1 gives κ = 3/2 (as SE-Sync reads it)."""
    g = read_g2o(g2o_file(HEAD + [E01[: -len(EYE21)] + EYE21[:-1] + "-1"]))
    assert g.kappa.tolist() == [1.5] and g.tau.tolist() == [1.0] and g.lines is not None and g.lines.tolist() == [5]


@pytest.mark.parametrize("case", list(MALFORMED), ids=list(MALFORMED))
def test_malformed_line_gives_file_line_message(g2o_file, case):
    lines, lineno, message = MALFORMED[case]
    path = g2o_file(lines, name="bad.g2o")
    with pytest.raises(InputError) as info:
        read_g2o(path)
    assert str(info.value) == f"{path}:{lineno}: {message}"
    assert info.value.line == lineno


@pytest.mark.parametrize("lines, message", [
    ([], "no VERTEX or EDGE lines"),
    (["# only a comment", ""], "no VERTEX or EDGE lines"),
    ([V0, V1], "no EDGE_SE3:QUAT lines"),
])
def test_file_level_errors_name_the_file(g2o_file, lines, message):
    path = g2o_file(lines if lines else "", name="empty.g2o")
    with pytest.raises(InputError) as info:
        read_g2o(path)
    assert str(info.value) == f"{path}: {message}"


def test_unreadable_files(tmp_path):
    with pytest.raises(InputError, match=r"missing\.g2o: cannot read: No such file or directory$"):
        read_g2o(tmp_path / "missing.g2o")
    binary = tmp_path / "binary.g2o"
    binary.write_bytes(b"\xff\xfe\x00VERTEX")
    with pytest.raises(InputError, match=r"binary\.g2o: not a text file$"):
        read_g2o(binary)


@pytest.mark.parametrize("case", list(MALFORMED), ids=list(MALFORMED))
def test_cli_prints_one_line_for_every_malformed_case(g2o_file, run_cli, case):
    lines, lineno, message = MALFORMED[case]
    path = g2o_file(lines, name="bad.g2o")
    code, out, err = run_cli("info", path)
    assert code == 1 and out == ""
    assert err == f"swarmpose info: error: {path}:{lineno}: {message}\n"


def test_cli_subprocess_exits_nonzero_with_one_line_and_no_traceback(g2o_file, run_process):
    lines, lineno, message = MALFORMED["no positive κ"]
    path = g2o_file(lines, name="bad.g2o")
    proc = run_process("info", path)
    assert proc.returncode != 0
    assert proc.stdout == ""
    assert "Traceback" not in proc.stderr
    assert proc.stderr.splitlines() == [f"swarmpose info: error: {path}:{lineno}: {message}"]


# The shared benchmark files ------------------------------------------------------------------------
# From ../shared/datasets/README.md: (d, n, m) and the SE-Sync cost f at the file's VERTEX guess.
DATASETS = {
    "parking-garage.g2o": (3, 1661, 6275),
    "sphere_bignoise_vertex3.g2o": (3, 2200, 8647),
    "torus3D.g2o": (3, 5000, 9048),
    "sphere2500.g2o": (3, 2500, 4949),
    "intel.g2o": (2, 1728, 2512),
    "input_M3500_g2o.g2o": (2, 3500, 5453),
}
VERTEX_COST = {
    "parking-garage.g2o": "1.6724e4",
    "sphere_bignoise_vertex3.g2o": "2.2492e8",
    "torus3D.g2o": "3.7722e6",
    "sphere2500.g2o": "2.577e6",
}


@pytest.mark.datasets
def test_readme_tables_match_the_values_used_here(datasets_dir):
    text = (datasets_dir / "README.md").read_text()
    for name, (d, n, m) in DATASETS.items():
        assert re.search(rf"^\| {re.escape(name)} \| {d} \| {n} \| {m} \|", text, re.M), name
    for name, cost in VERTEX_COST.items():
        assert re.search(rf"^\| {re.escape(name)} \| {re.escape(cost)} \|", text, re.M), name


@pytest.mark.datasets
@pytest.mark.parametrize("name", list(DATASETS))
def test_every_dataset_reads_with_its_n_and_m(dataset, name):
    d, n, m = DATASETS[name]
    g = read_g2o(dataset(name))
    assert (g.dimension, g.n, g.m) == (d, n, m)
    assert g.ids is None  # contiguous ids 0..n-1
    assert g.initial_t is not None and g.initial_R is not None
    assert g.initial_t.shape == (n, d) and g.initial_R.shape == (n, d, d)
    assert np.all(g.kappa > 0) and np.all(g.tau > 0)
    g.check_connected()


def _trace_of_inverse(A, r):
    """tr(A⁻¹) of the symmetric 3×3 block A[r:r+3, r:r+3]: sum of principal 2×2 minors / det."""
    a, b, c = A[r][r], A[r][r + 1], A[r][r + 2]
    d, e, f = A[r + 1][r + 1], A[r + 1][r + 2], A[r + 2][r + 2]
    minors = (d * f - e * e) + (a * f - c * c) + (a * d - b * b)
    det = a * (d * f - e * e) - b * (b * f - c * e) + c * (b * e - c * d)
    return minors / det


def _quaternion_matrix(qx, qy, qz, qw):
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    x, y, z, w = qx / norm, qy / norm, qz / norm, qw / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def independent_vertex_cost(path: Path) -> float:
    """SE-Sync cost at the VERTEX guess by a plain per-edge loop, sharing no code with
    swarmpose.tools.formats.g2o.

    f = Σ κ‖R_j − R_i R_ij‖²_F + τ‖t_j − t_i − R_i t_ij‖², τ = 3/tr(I_tt⁻¹), κ = 3/(2 tr(I_RR⁻¹)).
    """
    lines = path.read_text().splitlines()
    poses = {}
    for line in lines:
        tok = line.split()
        if tok and tok[0] == "VERTEX_SE3:QUAT":
            v = [float(s) for s in tok[2:9]]
            poses[int(tok[1])] = (np.array(v[:3]), _quaternion_matrix(*v[3:7]))
    total = 0.0
    for line in lines:
        tok = line.split()
        if not tok or tok[0] != "EDGE_SE3:QUAT":
            continue
        a, b = int(tok[1]), int(tok[2])
        v = [float(s) for s in tok[3:]]
        t_ij, R_ij, upper = np.array(v[:3]), _quaternion_matrix(*v[3:7]), v[7:]
        info = [[0.0] * 6 for _ in range(6)]
        k = 0
        for r in range(6):
            for c in range(r, 6):
                info[r][c] = info[c][r] = upper[k]
                k += 1
        tau = 3.0 / _trace_of_inverse(info, 0)
        kappa = 3.0 / (2.0 * _trace_of_inverse(info, 3))
        (t_i, R_i), (t_j, R_j) = poses[a], poses[b]
        total += kappa * float(np.sum((R_j - R_i @ R_ij) ** 2)) + tau * float(np.sum((t_j - t_i - R_i @ t_ij) ** 2))
    return total


def reader_vertex_cost(g: PoseGraph) -> float:
    assert g.initial_t is not None and g.initial_R is not None
    Ri, Rj = g.initial_R[g.i], g.initial_R[g.j]
    ti, tj = g.initial_t[g.i], g.initial_t[g.j]
    rot = np.sum((Rj - Ri @ g.R) ** 2, axis=(1, 2))
    tra = np.sum((tj - ti - np.einsum("kab,kb->ka", Ri, g.t)) ** 2, axis=1)
    return float(np.sum(g.kappa * rot + g.tau * tra))


def printed_precision(value: float, printed: str) -> float:
    """``value`` rounded to as many significant digits as ``printed`` shows (``2.577e6``: 4)."""
    digits = len(printed.lower().split("e")[0].replace(".", "").lstrip("0"))
    return float(f"{value:.{digits - 1}e}")


@pytest.mark.datasets
@pytest.mark.parametrize("name", list(VERTEX_COST))
def test_sesync_cost_at_the_vertex_guess_matches_the_readme(dataset, name):
    f_loop = independent_vertex_cost(dataset(name))
    assert printed_precision(f_loop, VERTEX_COST[name]) == float(VERTEX_COST[name])
    # the reader's weights and rotations give the same cost
    assert reader_vertex_cost(read_g2o(dataset(name))) == pytest.approx(f_loop, rel=1e-10)


def test_printed_precision_helper():
    assert printed_precision(2577312.0, "2.577e6") == 2.577e6
    assert printed_precision(16724.4, "1.6724e4") == 1.6724e4
    assert printed_precision(16725.6, "1.6724e4") != 1.6724e4


@pytest.mark.datasets
@pytest.mark.parametrize("name", ["parking-garage.g2o", "intel.g2o"])
def test_dataset_round_trip_is_exact(dataset, tmp_path, name):
    g = read_g2o(dataset(name))
    out = tmp_path / name
    write_g2o(out, g)
    assert_same_graph(g, read_g2o(out))
