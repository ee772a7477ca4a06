"""``swarmpose plot`` (tools/commands/plot.py, tools/plots/{inputs,team,bench}.py): run reports, g2o files
and benchmark documents become PNG figures of a reasonable size, the same bytes for the same input; the
readers give back what was written; bad input is a one-line error with exit code 1."""

from __future__ import annotations

import io
import json
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from swarmpose.geometry import so3
from swarmpose.problem.scenario import save_scenario
from swarmpose.tools.evaluation.truth import truth_for_poses
from swarmpose.tools.formats.g2o import write_g2o
from swarmpose.tools.plots.inputs import Poses
from swarmpose.tools.plots.team import align_to_truth
from swarmpose.tools.scenarios.generators import paper_ring
from tests.runtime_helpers import spawn_team
from tests.team_helpers import simulated_team
from tests.test_team_g2o import trajectory_scenario

Cli = Callable[..., tuple[int, str, str]]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def check_png(path: Path, size: tuple[int, int]) -> bytes:
    """A PNG of ``size`` pixels, 20 kB to 2 MB, with a drawing in it (not one flat colour)."""
    data = path.read_bytes()
    assert data.startswith(PNG_MAGIC) and 20_000 <= len(data) <= 2_000_000, len(data)
    image = Image.open(io.BytesIO(data))
    assert image.size == size
    assert len(image.convert("RGB").getcolors(maxcolors=1 << 20) or []) > 50
    return data


def observer_report(scenario: Any, estimator: str) -> dict[str, Any]:
    """A report shaped as the observer writes it, from a simulated team: its judge's ``estimates``,
    a history of the simulation's distance against time, the agents joining, one leaving and rejoining."""
    judge, estimates, sim = simulated_team(scenario, estimator)
    if estimator == "consensus":
        history = [{"t": 0.01 * k, "log10_distance": v}
                   for k, v in zip(sim["history"]["iteration"], sim["history"]["log10_distance"], strict=True)]
    else:
        gaps = (np.array(sim["history"]["cost"]) - sim["cost_centralized"]) / sim["cost_centralized"]
        history = [{"t": 0.05 * k, "log10_distance": float(np.log10(g)) if g > 0 else float("nan")}
                   for k, g in zip(sim["history"]["rounds"], gaps, strict=True)]
    events = [{"t": 0.1 * a, "event": "join", "agent": a} for a in judge.agents]
    events += [{"t": 1.0, "event": "leave", "agent": 1}, {"t": 1.5, "event": "join", "agent": 1}]
    distance = judge.evaluate(estimates)[0]
    return {"converged": True, "verdict": "converged", "estimator": judge.kind, "tol": 1e-6,
            "distance_to_equilibrium": distance, "verdict_s": history[-1]["t"] + 0.1,
            "estimates": judge.estimates_report(estimates), "history": history, "events": events}


def unified_poses(report: dict[str, Any]) -> list[dict[str, Any]]:
    """The report's unified ``poses`` [{id, owner, t, R, q}] of its consensus ``estimates``."""
    out = []
    for e in report["estimates"]:
        R = so3.exp(np.array(e["x"]))
        out.append({"id": e["id"], "owner": e["id"], "t": e["t"], "R": R.tolist(), "q": so3.to_quaternion(R).tolist()})
    return out


def write_json(path: Path, doc: Any) -> Path:
    path.write_text(json.dumps(doc))
    return path


def test_a_consensus_report_against_truth_is_drawn(run_cli: Cli, tmp_path: Path) -> None:
    scenario = paper_ring(5, seed=1)
    save_scenario(scenario, tmp_path / "ring.json")
    report = write_json(tmp_path / "report.json", observer_report(scenario, "consensus"))
    code, out, err = run_cli("plot", report, "--truth", tmp_path / "ring.json", "--out", tmp_path / "team.png")
    assert code == 0, err
    assert out.strip() == f"wrote {tmp_path / 'team.png'}"
    check_png(tmp_path / "team.png", (1680, 720))


def test_the_same_input_gives_the_same_bytes(run_cli: Cli, tmp_path: Path) -> None:
    scenario = paper_ring(5, seed=1)
    report = write_json(tmp_path / "report.json", observer_report(scenario, "consensus"))
    for name in ("a.png", "b.png"):
        assert run_cli("plot", report, "--out", tmp_path / name)[0] == 0
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()


def test_the_unified_poses_key_is_preferred_and_read_as_the_estimates(run_cli: Cli, tmp_path: Path) -> None:
    """A report with ``poses`` draws the same picture as one with the same poses as ``estimates``;
    with both, ``poses`` is what is drawn (here: with the estimates' rotations read from q alone)."""
    doc = observer_report(paper_ring(5, seed=1), "consensus")
    poses = unified_poses(doc)
    write_json(tmp_path / "estimates.json", doc)
    shifted = [{**e, "t": (np.array(e["t"]) + 5.0).tolist()} for e in doc["estimates"]]
    from_q = [{k: v for k, v in p.items() if k != "R"} for p in poses]
    write_json(tmp_path / "both.json", {**doc, "estimates": shifted, "poses": from_q})
    for name in ("estimates", "both"):
        assert run_cli("plot", tmp_path / f"{name}.json", "--out", tmp_path / f"{name}.png")[0] == 0
    # same title line (the file names differ in it): compare the pose panels' pixels, left of the curve
    a = np.asarray(Image.open(tmp_path / "estimates.png").convert("RGB"))[40:, :760]
    b = np.asarray(Image.open(tmp_path / "both.png").convert("RGB"))[40:, :760]
    assert np.array_equal(a, b)


def test_a_gauss_newton_team_of_trajectories_with_its_graph(run_cli: Cli, tmp_path: Path) -> None:
    """Three agents owning ten poses each (coloured by agent), edges from the team's g2o file."""
    scenario = trajectory_scenario(tmp_path, 3)
    judge, estimates, _ = simulated_team(scenario, "gauss-newton")
    write_g2o(tmp_path / "team.g2o", judge.graph, *judge.poses(estimates))
    report = write_json(tmp_path / "report.json", observer_report(scenario, "gauss-newton"))
    for plane in ("xy", "yz"):
        code, _, err = run_cli("plot", report, "--graph", tmp_path / "team.g2o", "--plane", plane,
                               "--out", tmp_path / f"{plane}.png")
        assert code == 0, err
        check_png(tmp_path / f"{plane}.png", (1680, 720))


def test_a_two_dimensional_team_and_a_simulate_report(run_cli: Cli, tmp_path: Path) -> None:
    """``swarmpose simulate``'s own report (history by iteration) of a 2-D ring, and its g2o file."""
    scenario = paper_ring(6, seed=2, dimension=2)
    judge, estimates, sim = simulated_team(scenario)
    write_json(tmp_path / "sim.json", sim)
    save_scenario(scenario, tmp_path / "ring2d.json")
    code, _, err = run_cli("plot", tmp_path / "sim.json", "--truth", tmp_path / "ring2d.json", "--out",
                           tmp_path / "sim.png")
    assert code == 0, err
    check_png(tmp_path / "sim.png", (1680, 720))
    write_g2o(tmp_path / "team.g2o", judge.graph, *judge.poses(estimates))
    assert run_cli("plot", tmp_path / "team.g2o", "--out", tmp_path / "g2o.png")[0] == 0
    check_png(tmp_path / "g2o.png", (840, 780))


def bench_documents() -> dict[str, dict[str, Any]]:
    """One document of each drawn benchmark, with the keys tools/bench/*.py write."""
    runtime = {"benchmark": "runtime", "tol": 1e-6, "rate_hz": "auto", "lease_ms": 5000, "results": [
        {"agents": n, "converged": n < 40, "launch_to_converged_s": 2.0 + n / 4 if n < 40 else None,
         "all_alive_to_converged_s": n / 8 if n < 40 else None, "iterations_median": 10 * n,
         "sim_sync_iterations": 12 * n, "wall_s": 3.0 + n / 4, "rate_hz": min(100.0, 500 / n)}
        for n in (5, 10, 20, 40)]}
    faults = {"benchmark": "faults", "agents": 20, "rate_hz": 50.0, "tol": 1e-6, "results": [
        {"case": name, "converged": s is not None, "seconds_to_converge": s, "iterations_median": 100,
         "ratio_to_fault_free": None if s is None else s / 3.0}
        for name, s in (("fault-free", 3.0), ("loss 30%", 6.0), ("delay 100 ms", None))]}
    gap = [[0.0, 3.0], [5.0, 0.5], [10.0, -2.0]]
    distributed = {"benchmark": "distributed", "tol": 1e-6, "timeout_s": 600, "datasets": [
        {"dataset": "sphere2500.g2o", "agents": k, "converged": True, "relative_gap": 5e-8,
         "seconds_after_all_alive": 12.0 + k, "gap_over_time": gap} for k in (4, 8)], "teams": [
        {"team": team, "estimator": est, "converged": True, "error_to_truth": {
            "relative_rotation_deg": {"rms": rms, "max": 2 * rms},
            "measurement_relative_rotation_deg": {"rms": 3.4, "max": 7.0}}}
        for team, est, rms in (("paper-ring-5", "consensus", 90.1), ("paper-ring-5", "gauss-newton", 6.3))]}
    return {"runtime": runtime, "faults": faults, "distributed": distributed}


@pytest.mark.parametrize("kind", ["runtime", "faults", "distributed"])
def test_benchmark_documents_are_drawn(run_cli: Cli, tmp_path: Path, kind: str) -> None:
    doc = write_json(tmp_path / f"{kind}.json", bench_documents()[kind])
    code, _, err = run_cli("plot", doc, "--out", tmp_path / f"{kind}.png")
    assert code == 0, err
    data = (tmp_path / f"{kind}.png").read_bytes()
    assert data.startswith(PNG_MAGIC) and 20_000 <= len(data) <= 2_000_000
    assert min(Image.open(io.BytesIO(data)).size) >= 400


@pytest.mark.processes
def test_a_real_spawn_report_is_drawn(run_cli: Cli, tmp_path: Path) -> None:
    """Five agent processes of the paper ring: their report, against the scenario's truth."""
    save_scenario(paper_ring(5, seed=1), tmp_path / "ring.json")
    proc, report = spawn_team(tmp_path / "ring.json", tmp_path)
    assert proc.returncode == 0, proc.stderr
    path = write_json(tmp_path / "report.json", report)
    code, _, err = run_cli("plot", path, "--truth", tmp_path / "ring.json", "--out", tmp_path / "spawn.png")
    assert code == 0, err
    check_png(tmp_path / "spawn.png", (1680, 720))


TUM_LINE = "0 0 0 0 0 0 0 1"


@pytest.mark.parametrize(("setup", "args", "message"), [
    ({}, ["missing.json"], "input missing.json: no such file"),
    ({"r.json": "{"}, ["r.json"], "r.json:1: not valid JSON"),
    ({"r.json": "[1, 2]"}, ["r.json"], "expected a JSON object"),
    ({"r.json": '{"format": "swarmpose-scenario/1"}'}, ["r.json"], "a scenario, not a run report"),
    ({"r.json": '{"verdict": "converged"}'}, ["r.json"], "neither a run report"),
    ({"r.json": '{"estimates": []}'}, ["r.json"], "estimates: is empty"),
    ({"r.json": '{"estimates": [{"id": 0, "t": [1, 2, 3], "x": [0, 0]}]}'}, ["r.json"],
     "estimates[0].x: has shape (2,), expected (3,)"),
    ({"r.json": '{"estimates": [{"id": 0, "t": [1, 2, 3, 4], "x": [0, 0, 0]}]}'}, ["r.json"],
     "estimates[0].t: expected 2 or 3 coordinates"),
    ({"r.json": '{"poses": [{"id": 0, "t": [0, 0, 0], "q": [0, 0, 0, 0]}]}'}, ["r.json"], "poses[0].q"),
    ({"r.json": '{"benchmark": "solve"}'}, ["r.json"], "benchmark 'solve' has no figure"),
    ({"b.json": '{"benchmark": "faults", "results": []}'}, ["b.json", "--truth", "t.txt"],
     "--truth and --graph apply to run reports"),
    ({"r.json": "REPORT2D"}, ["r.json", "--plane", "xz"], "--plane xz needs a 3-D team"),
    ({"r.json": "REPORT", "t.txt": "9 0 0 0 0 0 0 1\n"}, ["r.json", "--truth", "t.txt"],
     "1 poses for 4: a truth file's poses are matched by id"),
    ({"r.json": "REPORT", "t.txt": "0 0 0 0 0 0 1\n"}, ["r.json", "--truth", "t.txt"],
     "t.txt:1: 7 numbers: a trajectory line has 8"),
    ({"r.json": "REPORT", "t.txt": "0.5 0 0 0 0 0 0 1\n"}, ["r.json", "--truth", "t.txt"],
     "t.txt: 1 poses for 4"),
    ({"r.json": "REPORT", "g.g2o": "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\nVERTEX_SE3:QUAT 9 0 0 0 0 0 0 1\n"
      "EDGE_SE3:QUAT 0 9 1 0 0 0 0 0 1 " + " ".join(["1", "0", "0", "0", "0", "0", "1", "0", "0", "0", "0", "1",
                                                      "0", "0", "0", "1", "0", "0", "1", "0", "1"]) + "\n"},
     ["r.json", "--graph", "g.g2o"], "the graph has pose ids the estimate lacks: 9"),
    ({"g.g2o": "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n"}, ["g.g2o"], "no VERTEX lines: no poses to draw"),
])
def test_bad_input_is_a_one_line_error(run_cli: Cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                       setup: dict[str, str], args: list[str], message: str) -> None:
    monkeypatch.chdir(tmp_path)
    texts = {"REPORT": json.dumps(observer_report(paper_ring(4, seed=0), "consensus")),
             "REPORT2D": json.dumps(observer_report(paper_ring(4, seed=0, dimension=2), "consensus"))}
    for name, text in setup.items():
        Path(name).write_text(texts.get(text, text))
    out = [] if "--out" in args else ["--out", "x.png"]
    code, _, err = run_cli("plot", *args, *out)
    assert code == 1, err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not Path("x.png").exists()


def test_an_output_that_is_no_png_or_cannot_be_written_is_a_usage_error(run_cli: Cli, tmp_path: Path) -> None:
    """--out is checked before anything is read or drawn: exit 2 (usage), one line."""
    for out, message in ((tmp_path / "x.svg", "must name a .png file"),
                         (tmp_path / "no" / "x.png", "does not exist")):
        code, _, err = run_cli("plot", tmp_path / "missing.json", "--out", out)
        assert code == 2 and message in err and "Traceback" not in err, err


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 8), seed=st.integers(0, 2**32 - 1), kind=st.sampled_from(["tum", "kitti", "stamped"]))
def test_tum_and_kitti_truth_reads_back(n: int, seed: int, kind: str) -> None:
    """A TUM file stamped with pose ids is matched by id (any row order), a KITTI file and a TUM file
    of real stamps by order; the truth of every pose comes back exactly."""
    rng = np.random.default_rng(seed)
    t, R = rng.normal(0, 50, (n, 3)), so3.random_rotations(rng, n)
    ids = np.sort(rng.choice(1000, size=n, replace=False)) if kind == "tum" else np.arange(n)
    rows_order = rng.permutation(n) if kind == "tum" else np.arange(n)
    if kind == "kitti":
        rows = np.concatenate([R, t[:, :, None]], axis=2).reshape(n, 12)
    else:
        stamps = ids.astype(float) if kind == "tum" else 1.6e9 + 0.1 * np.arange(n) + 0.05
        rows = np.column_stack([stamps, t, so3.to_quaternion(R)])[rows_order]
    text = "# a comment\n\n" + "\n".join(" ".join(repr(float(v)) for v in row) for row in rows) + "\n"
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"truth.{kind}"
        path.write_text(text)
        truth = truth_for_poses(path, ids, 3)
    assert truth.edges is None
    assert np.abs(truth.t - t).max() <= 1e-9 * max(1.0, np.abs(t).max()) and np.abs(truth.R - R).max() <= 1e-12


def test_an_estimate_moved_rigidly_aligns_back_onto_the_truth() -> None:
    """The estimate is the truth in another frame (rotated, shifted), one truth pose missing: aligned,
    it lies on the truth to round-off, and the unmatched pose has no target."""
    rng = np.random.default_rng(3)
    t, R = rng.normal(0, 5, (6, 3)), so3.random_rotations(rng, 6)
    Rg, tg = so3.random_rotations(rng), rng.normal(0, 10, 3)
    estimate = Poses(ids=np.arange(6), t=t @ Rg.T + tg, R=Rg @ R)
    truth = Poses(ids=np.arange(5), t=t[:5], R=R[:5])
    moved, target, errors = align_to_truth(estimate, truth)
    assert errors.shape == (5,) and errors.max() <= 1e-12
    assert np.abs(moved.t[:5] - t[:5]).max() <= 1e-12 and np.abs(moved.R - R).max() <= 1e-12
    assert np.isnan(target[5]).all()
