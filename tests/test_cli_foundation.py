"""The foundation's command line: --help, --version, ``scenario make|from-g2o`` and ``info``."""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import swarmpose
from swarmpose.problem.scenario import load_scenario
from swarmpose.tools.cli import COMMANDS
from swarmpose.tools.scenarios import generators

REQUIRED_KEYS = {"dimension", "n", "m", "connected", "degree", "lambda2", "lambda_max"}
EYE21 = "1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1"
REPO = Path(__file__).resolve().parents[1]


def edge(i, j):
    return f"EDGE_SE3:QUAT {i} {j} 1 0 0 0 0 0 1 {EYE21}"


def info_json(run_cli, path):
    code, out, err = run_cli("info", path, "--json", "-")
    assert code == 0 and err == ""
    return json.loads(out)


# --help / --version ----------------------------------------------------------------------------
def test_help_lists_the_commands(run_process):
    proc = run_process("--help")
    assert proc.returncode == 0 and proc.stderr == ""
    assert proc.stdout.startswith("usage: swarmpose")
    for command in ("scenario", "info"):
        assert command in proc.stdout


def test_version_matches_the_package_and_pyproject(run_process):
    proc = run_process("--version")
    assert proc.returncode == 0
    assert proc.stdout.strip() == f"swarmpose {swarmpose.__version__}"
    pyproject = REPO / "pyproject.toml"
    if pyproject.is_file():
        assert tomllib.loads(pyproject.read_text())["project"]["version"] == swarmpose.__version__


def test_no_command_prints_help(run_cli):
    code, out, _ = run_cli()
    assert code == 0 and out.startswith("usage: swarmpose")


def test_subcommand_help(run_cli):
    for argv in (("info", "--help"), ("scenario", "make", "--help"), ("scenario", "from-g2o", "--help")):
        code, out, _ = run_cli(*argv)
        assert code == 0 and out.startswith("usage: swarmpose")


# info -------------------------------------------------------------------------------------------
def test_info_json_of_the_paper_ring(scenario_file, run_cli):
    path = scenario_file("paper-ring", seed=4)
    facts = info_json(run_cli, path)
    assert REQUIRED_KEYS | {"consistency"} <= set(facts)
    assert (facts["dimension"], facts["n"], facts["m"], facts["connected"]) == (3, 5, 10, True)
    assert facts["degree"] == {"min": 2.0, "median": 2.0, "max": 2.0}
    assert facts["lambda2"] == pytest.approx(2 - 2 * math.cos(2 * math.pi / 5), abs=1e-12)
    assert facts["lambda_max"] == pytest.approx(2 - 2 * math.cos(4 * math.pi / 5), abs=1e-12)
    # consistency: ‖Σ_i Σ_j t̃_ij‖ and ‖Σ_i Σ_j x̃_ij‖ of the raw measurements, recomputed here
    doc = json.loads(path.read_text())
    t_sum = np.sum([m["t"] for m in doc["measurements"]], axis=0)
    x_sum = np.sum([Rotation.from_matrix(m["R"]).as_rotvec() for m in doc["measurements"]], axis=0)
    assert facts["consistency"]["minimal_violation_t"] == pytest.approx(np.linalg.norm(t_sum), rel=1e-12)
    assert facts["consistency"]["minimal_violation_x"] == pytest.approx(np.linalg.norm(x_sum), rel=1e-12)
    assert facts["consistency"]["minimal_violation_x"] > 0  # raw noisy measurements are not consistent


def test_info_of_a_pairwise_consistent_scenario_reports_zero_violation(g2o_file, tmp_path, run_cli):
    # from-g2o on a file measuring one direction only: the reverses are exact inverses, so
    # x̃_ji = −x̃_ij and the rotation sum vanishes (to rounding).
    src = g2o_file(["VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1", "VERTEX_SE3:QUAT 1 0 0 0 0 0 0 1",
                    "VERTEX_SE3:QUAT 2 0 0 0 0 0 0 1", "EDGE_SE3:QUAT 0 1 1 0 0 0.1 0.2 0.3 1 " + EYE21,
                    "EDGE_SE3:QUAT 1 2 0 1 0 -0.3 0.1 0 1 " + EYE21])
    out = tmp_path / "pair.json"
    assert run_cli("scenario", "from-g2o", src, "--out", out)[0] == 0
    facts = info_json(run_cli, out)
    assert facts["consistency"]["minimal_violation_x"] < 1e-15
    assert (facts["n"], facts["m"]) == (3, 4)


def test_info_json_of_a_g2o_file_counts_repeated_measurements(g2o_file, run_cli):
    path = g2o_file([edge(0, 1), edge(0, 1), edge(1, 0), edge(1, 2), edge(2, 3), edge(3, 0)])
    facts = info_json(run_cli, path)
    assert REQUIRED_KEYS <= set(facts) and "consistency" not in facts
    assert (facts["dimension"], facts["n"], facts["m"], facts["connected"]) == (3, 4, 6, True)
    L = np.array([[4, -3, 0, -1], [-3, 4, -1, 0], [0, -1, 2, -1], [-1, 0, -1, 2]], dtype=float)
    ev = np.linalg.eigvalsh(L)
    assert facts["degree"] == {"min": 2.0, "median": 3.0, "max": 4.0}  # 0–1 counted three times
    assert facts["lambda2"] == pytest.approx(ev[1], rel=1e-12)
    assert facts["lambda_max"] == pytest.approx(ev[-1], rel=1e-12)


def test_info_of_a_disconnected_g2o_file(g2o_file, run_cli):
    path = g2o_file([edge(0, 1), edge(2, 3)])
    facts = info_json(run_cli, path)
    assert facts["connected"] is False and facts["components"] == 2
    assert facts["lambda2"] == 0.0 and facts["lambda_max"] == pytest.approx(2.0)
    code, out, _ = run_cli("info", path)
    assert code == 0 and "no (2 components)" in out


def test_info_text_output(scenario_file, run_cli):
    path = scenario_file("grid", width=3, height=2, seed=0)
    code, out, err = run_cli("info", path)
    assert code == 0 and err == ""
    assert f"{path} (scenario, 3-D)" in out
    assert "poses n = 6, measurements m = 14, edges = 7, agents = 6" in out
    assert "connected: yes" in out and "λ2 = 1" in out and "minimal consistency" in out


def test_info_subprocess_prints_json(scenario_file, run_process):
    path = scenario_file("paper-ring", seed=0)
    proc = run_process("info", path, "--json", "-")
    assert proc.returncode == 0 and proc.stderr == ""
    facts = json.loads(proc.stdout)
    assert (facts["n"], facts["m"]) == (5, 10)


@pytest.mark.datasets
def test_info_on_every_dataset(dataset, run_cli):
    # (d, n, m) from ../shared/datasets/README.md (test_g2o checks the table against the README)
    datasets = {
        "parking-garage.g2o": (3, 1661, 6275),
        "sphere_bignoise_vertex3.g2o": (3, 2200, 8647),
        "torus3D.g2o": (3, 5000, 9048),
        "sphere2500.g2o": (3, 2500, 4949),
        "intel.g2o": (2, 1728, 2512),
        "input_M3500_g2o.g2o": (2, 3500, 5453),
    }
    for name, (d, n, m) in datasets.items():
        facts = info_json(run_cli, dataset(name))
        assert (facts["dimension"], facts["n"], facts["m"], facts["connected"]) == (d, n, m, True), name
        assert 0 < facts["lambda2"] < facts["lambda_max"]
        assert facts["degree"]["min"] >= 1


# scenario make / from-g2o -----------------------------------------------------------------------
def test_scenario_make_matches_the_generator_and_is_reproducible(tmp_path, run_cli):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    argv = ["scenario", "make", "paper-ring", "--agents", "7", "--seed", "3", "--noise-t", "0.2", "--noise-r", "4"]
    code, out, err = run_cli(*argv, "--out", a)
    assert code == 0 and err == ""
    assert out.strip() == f"wrote {a}: paper-ring-7, 7 agents, 7 edges, 14 measurements"
    assert run_cli(*argv, "--out", b)[0] == 0
    assert a.read_bytes() == b.read_bytes()
    expected = generators.paper_ring(7, seed=3, noise_t=0.2, noise_r_deg=4.0)
    assert load_scenario(a).to_dict() == expected.to_dict()
    assert json.loads(a.read_text())["noise"]["t_std_m"] == 0.2


@pytest.mark.parametrize("argv, n, edges", [
    (["grid", "--agents", "12"], 12, 17),  # 3 × 4
    (["grid", "--width", "5", "--height", "2"], 10, 13),
    (["random-geometric", "--agents", "30", "--seed", "2"], 30, None),
    (["paper-ring", "--dimension", "2"], 5, 5),
])
def test_scenario_make_kinds(tmp_path, run_cli, argv, n, edges):
    out = tmp_path / "s.json"
    code, _, err = run_cli("scenario", "make", *argv, "--out", out)
    assert code == 0 and err == ""
    s = load_scenario(out)
    assert s.n == n
    if edges is not None:
        assert len(s.edges) == edges
    assert s.measurements.m == 2 * len(s.edges)


def test_scenario_from_g2o_cli(g2o_file, tmp_path, run_cli):
    src = g2o_file(["VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1", "VERTEX_SE3:QUAT 1 1 0 0 0 0 0 1",
                    "VERTEX_SE3:QUAT 2 2 0 0 0 0 0 1", "VERTEX_SE3:QUAT 3 3 0 0 0 0 0 1",
                    edge(0, 1), edge(1, 2), edge(2, 3), edge(3, 0)], name="loop.g2o")
    out = tmp_path / "loop.json"
    code, stdout, err = run_cli("scenario", "from-g2o", src, "--agents", "2", "--out", out)
    assert code == 0 and err == ""
    assert stdout.strip() == f"wrote {out}: loop-2agents, 4 poses, 2 agents, 8 measurements"
    s = load_scenario(out)
    assert s.owner is not None and s.derived is not None
    assert s.owner.tolist() == [0, 0, 1, 1] and int(s.derived.sum()) == 4


@pytest.mark.parametrize("argv, message", [
    (["scenario", "make", "paper-ring", "--agents", "2"],
     "swarmpose scenario: error: paper-ring needs at least 3 agents"),
    (["scenario", "from-g2o", "{src}", "--agents", "9"],
     "swarmpose scenario: error: --agents must be in [1, 2], got 9"),
    (["scenario", "from-g2o", "{missing}"],
     "swarmpose scenario: error: {missing}: cannot read: No such file or directory"),
])
def test_scenario_errors_are_one_line(g2o_file, tmp_path, run_cli, argv, message):
    fill = {"src": str(g2o_file([edge(0, 1)])), "missing": str(tmp_path / "missing.g2o")}
    argv = [a.format(**fill) for a in argv]
    code, out, err = run_cli(*argv, "--out", tmp_path / "x.json")
    assert code == 1 and out == ""
    assert err == message.format(**fill) + "\n"
    assert not (tmp_path / "x.json").exists()


def test_usage_errors_exit_two(tmp_path, run_cli):
    code, _, err = run_cli("scenario", "make", "hexagon", "--out", tmp_path / "x.json")
    assert code == 2 and "invalid choice" in err
    code, _, err = run_cli("info")
    assert code == 2 and "required" in err


@pytest.mark.parametrize("argv, message", [
    (["scenario", "from-g2o", "g.g2o", "--agents", "0", "--out", "x.json"],
     "swarmpose scenario from-g2o: error: argument --agents: expected an integer in [1, ∞), got 0"),
    (["spawn", "ring.json", "--tol", "0"], "spawn: error: argument --tol: expected a number in (0, ∞), got 0"),
    (["spawn", "ring.json", "--rate", "-5"], "argument --rate: expected 'auto' or a number in [0, ∞), got -5"),
    (["spawn", "ring.json", "--loss", "1.5"], "argument --loss: expected a number in [0, 1), got 1.5"),
    (["simulate", "ring.json", "--drop", "nan"], "argument --drop: expected a number in [0, 1), got nan"),
    (["scenario", "make", "paper-ring", "--out", "/nonexistent/dir/r.json"],
     "argument --out: /nonexistent/dir/r.json: folder /nonexistent/dir does not exist"),
    (["solve", "g.g2o", "--json", "/nonexistent/r.json"], "argument --json: /nonexistent/r.json: folder /nonexistent"),
    (["scenario", "split", "ring.json", "--out-dir", "/proc/version/x"], "argument --out-dir: /proc/version/x: cannot"),
])
def test_bad_numbers_and_paths_are_usage_errors_before_any_work(run_cli, argv, message):
    code, out, err = run_cli(*argv)
    assert code == 2 and out == "" and message in err and len(err.strip().splitlines()) == 1, err


def test_every_flag_has_help():
    from swarmpose.tools.cli import build_parser

    def walk(parser, path):
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    yield from walk(sub, [*path, name])
            elif not isinstance(action, (argparse._HelpAction, argparse._VersionAction)) and not action.help:
                yield f"{' '.join(path)} {action.option_strings or action.dest}"

    assert list(walk(build_parser(), ["swarmpose"])) == []


def test_a_command_imports_only_its_own_module():
    """``swarmpose observe`` registers and imports the observe command alone: none of the other
    command modules, no SciPy, no Matplotlib (on a saturated host the full CLI's imports took
    longer than an observer's whole budget); ``--help`` still lists every command."""
    program = (
        "import contextlib, io, sys\n"
        "from swarmpose.tools.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n"
        "        main(['observe', '--help'])\n"
        "    except SystemExit:\n"
        "        pass\n"
        "print(' '.join(sorted(m for m in sys.modules if m.startswith('swarmpose.tools.commands.')\n"
        "                      or m.split('.')[0] in ('scipy', 'matplotlib'))))\n"
    )
    loaded = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, check=True,
                            timeout=60).stdout.split()
    assert loaded == ["swarmpose.tools.commands.observe"]
    listing = subprocess.run([sys.executable, "-m", "swarmpose.tools.cli", "--help"], capture_output=True, text=True,
                             check=True, timeout=60).stdout
    assert all(f"    {name}" in listing for name in COMMANDS)
