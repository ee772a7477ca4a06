"""``swarmpose solve``, ``swarmpose scenario perturb`` and ``swarmpose bench solve`` end to end:
outputs re-read and evaluated independently, JSON keys, TUM format, one-line errors."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from swarmpose.errors import SwarmposeError
from swarmpose.geometry import so3
from swarmpose.tools.commands import scenario as cmd_scenario
from swarmpose.tools.formats.g2o import read_g2o, write_g2o
from tests.test_pgo_cost import loop_cost, random_graph

DATASETS = ["parking-garage.g2o", "sphere_bignoise_vertex3.g2o", "torus3D.g2o", "sphere2500.g2o",
            "intel.g2o", "input_M3500_g2o.g2o"]
EYE21 = "1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1"


@pytest.mark.datasets
@pytest.mark.parametrize("name", DATASETS)
def test_solution_file_reproduces_the_reported_cost(
    dataset: Callable[[str], Path], run_cli: Callable[..., tuple[int, str, str]], tmp_path: Path, name: str
) -> None:
    sol, tum, report = tmp_path / "sol.g2o", tmp_path / "traj.txt", tmp_path / "report.json"
    code, out, err = run_cli("solve", dataset(name), "--out", sol, "--tum", tum, "--json", report)
    assert code == 0, err
    data = json.loads(report.read_text())
    for key in ("method", "n", "m", "cost", "cost_rotation", "cost_translation", "iterations", "time_s", "converged"):
        assert key in data
    assert set(data["iterations"]) == {"rs", "ps"}
    assert set(data["time_s"]) == {"read", "init", "rs", "ps", "total"}
    assert data["method"] == "rs+ps" and data["converged"] is True
    solution = read_g2o(sol)
    original = read_g2o(dataset(name))
    assert solution.initial_t is not None and solution.initial_R is not None  # the solution's VERTEX lines
    assert np.array_equal(solution.t, original.t) and solution.m == original.m
    assert loop_cost(solution, solution.initial_t, solution.initial_R) == pytest.approx(data["cost"], rel=1e-9)
    assert data["cost"] == pytest.approx(data["cost_rotation"] + data["cost_translation"], rel=1e-12)
    rows = np.loadtxt(tum)
    assert rows.shape == (original.n, 8)
    assert np.allclose(np.linalg.norm(rows[:, 4:], axis=1), 1.0)
    assert np.allclose(rows[:, 1 : 1 + original.dimension], solution.initial_t)
    if original.dimension == 3:
        assert np.allclose(so3.from_quaternion(rows[:, 4:]), solution.initial_R, atol=1e-12)


def test_methods_structure_and_full_information(run_cli: Callable[..., tuple[int, str, str]], tmp_path: Path) -> None:
    graph, _, _ = random_graph(np.random.default_rng(3), n=30, loops=30, rot_std=0.05, trans_std=0.1)
    path = tmp_path / "g.g2o"
    write_g2o(path, graph)
    costs = {}
    for method in ("chordal", "rs", "rs+ps", "ps"):
        report = tmp_path / f"{method}.json"
        code, out, err = run_cli("solve", path, "--method", method, "--json", report)
        assert code == 0, err
        costs[method] = json.loads(report.read_text())["cost"]
    assert costs["rs+ps"] <= costs["rs"] and costs["rs+ps"] <= costs["chordal"]
    assert costs["ps"] == pytest.approx(costs["rs+ps"], rel=1e-9)
    report = tmp_path / "full.json"
    code, out, err = run_cli("solve", path, "--information", "full", "--init", "file", "--structure", "--json", report)
    assert code == 0, err
    data = json.loads(report.read_text())
    assert data["information"] == "full" and data["cost_sesync"] >= costs["rs+ps"] * (1 - 1e-9)
    assert data["structure"]["weights"] == "equal" and data["structure"]["abar"] > 0
    assert "ā =" in out


def _g2o(tmp_path: Path, lines: list[str]) -> Path:
    path = tmp_path / "bad.g2o"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize(
    ("lines", "message"),
    [
        ([f"EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 {EYE21}", f"EDGE_SE3:QUAT 2 3 1 0 0 0 0 0 1 {EYE21}"], "disconnected"),
        ([f"EDGE_SE3:QUAT 0 1 nan 0 0 0 0 0 1 {EYE21}"], "not finite"),
        (["VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1", "VERTEX_SE3:QUAT 0 1 0 0 0 0 0 1",
          f"EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 {EYE21}"], "duplicate vertex id 0"),
        ([f"EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 {EYE21}"], "no VERTEX lines"),
    ],
)
def test_bad_input_is_a_one_line_error(run_cli: Callable[..., tuple[int, str, str]], tmp_path: Path, lines: list[str],
                                       message: str) -> None:
    extra = ["--init", "file"] if message == "no VERTEX lines" else []
    code, out, err = run_cli("solve", _g2o(tmp_path, lines), *extra)
    assert code == 1
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def _perturb(*argv: str | Path) -> int:
    parser = argparse.ArgumentParser(prog="swarmpose")
    cmd_scenario.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["scenario", "perturb", *map(str, argv)])
    return args.func(args)


def test_perturb_eta_and_isotropic(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    graph, t_true, R_true = random_graph(np.random.default_rng(8), n=40, loops=40, rot_std=0.02, trans_std=0.05)
    path, ref = tmp_path / "g.g2o", tmp_path / "ref.g2o"
    write_g2o(path, graph)
    write_g2o(ref, graph, t_true, R_true)
    assert _perturb(path, "--eta", "1", "--reference", ref, "--out", tmp_path / "same.g2o") == 0
    same = read_g2o(tmp_path / "same.g2o")
    assert np.allclose(same.t, graph.t, atol=1e-12) and np.allclose(same.R, graph.R, atol=1e-12)
    assert _perturb(path, "--eta", "0", "--reference", ref, "--out", tmp_path / "clean.g2o") == 0
    clean = read_g2o(tmp_path / "clean.g2o")
    assert loop_cost(clean, t_true, R_true) < 1e-18
    for name in ("a", "b"):
        assert _perturb(path, "--rot-noise-deg", "1", "--trans-noise", "0.1", "--seed", "3", "--reference", ref,
                        "--out", tmp_path / f"{name}.g2o") == 0
    assert (tmp_path / "a.g2o").read_text() == (tmp_path / "b.g2o").read_text()
    assert "wrote" in capsys.readouterr().out
    with pytest.raises(SwarmposeError, match="either --eta"):
        _perturb(path, "--eta", "2", "--trans-noise", "1", "--out", tmp_path / "x.g2o")
    with pytest.raises(SwarmposeError, match="both noise levels"):
        _perturb(path, "--rot-noise-deg", "1", "--out", tmp_path / "x.g2o")


def test_bench_solve_writes_json(run_cli: Callable[..., tuple[int, str, str]], tmp_path: Path) -> None:
    graph, _, _ = random_graph(np.random.default_rng(4), n=20, loops=20)
    folder = tmp_path / "data"
    folder.mkdir()
    write_g2o(folder / "small.g2o", graph)
    report = tmp_path / "bench.json"
    code, out, err = run_cli("bench", "solve", "--datasets", folder, "--repeats", "1", "--grid", "10",
                             "--lattices", "12", "--lattice-repeats", "2", "--json", report)
    assert code == 0, err
    data = json.loads(report.read_text())
    row = data["datasets"][0]
    assert row["file"] == "small.g2o" and row["rs+ps"]["cost"] <= row["chordal"]["cost"]
    assert data["structure_grid"]["n"] == 100
    assert [r["file"] for r in data["lattices"]] == ["lattice-2d-3x4", "lattice-3d-2x2x3"]
    assert [(r["dimension"], r["n"], r["m"]) for r in data["lattices"]] == [(2, 12, 17), (3, 12, 20)]
    assert data["lattice_repeats"] == 2 and len(data["load_average"]["start"]) == 3
    for r in [row, *data["lattices"]]:
        assert len(r["load_average"]) == 3 and r["rs+ps"]["cpu_s"] > 0
        assert r["rs+ps"]["cost"] <= r["rs"]["cost"]
        if data["gtsam"]:
            assert r["rsps_cost_le_gtsam"] is True
            assert r["ratio_cpu_rsps_over_gtsam"] == pytest.approx(r["rs+ps"]["cpu_s"] / r["gtsam"]["cpu_s"])
    assert "lattice-3d-2x2x3" in out and "load average" in out
    assert run_cli("bench", "solve", "--datasets", folder, "--lattices", "1")[0] == 2
