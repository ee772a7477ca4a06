"""``swarmpose simulate`` and ``swarmpose figures`` end to end (in-process CLI)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

REQUIRED_KEYS = {"converged", "iterations", "distance_to_equilibrium", "history", "consistency", "drift",
                 "estimates", "equilibrium", "error_to_truth"}


def _read(path: Path) -> dict:
    return json.loads(path.read_text())


def test_simulate_pose_writes_the_report(
    run_cli: Callable[..., tuple[int, str, str]], scenario_file: Callable[..., Path], tmp_path: Path
) -> None:
    scenario = scenario_file("paper-ring", agents=5, seed=0)
    out = tmp_path / "run.json"
    code, stdout, _ = run_cli("simulate", scenario, "--json", out)
    assert code == 0, stdout
    doc = _read(out)
    assert REQUIRED_KEYS <= doc.keys()
    assert doc["converged"] is True and doc["distance_to_equilibrium"] < 1e-9
    assert doc["drift"] is None
    assert set(doc["consistency"]) >= {"minimal_violation_t", "minimal_violation_x"}
    assert doc["consistency"]["minimal_violation_x"] < 1e-12
    assert doc["history"]["log10_distance"][-1] < -9 and len(doc["history"]["iteration"]) <= 200
    assert [e["id"] for e in doc["estimates"]] == list(range(5))
    assert len(doc["equilibrium"][0]["t"]) == 3 and len(doc["equilibrium"][0]["x"]) == 3
    est = np.array([e["t"] for e in doc["estimates"]])
    eq = np.array([e["t"] for e in doc["equilibrium"]])
    assert np.linalg.norm(est - eq) / np.linalg.norm(eq) < 1e-9
    err = doc["error_to_truth"]
    assert {"rotation_deg", "translation_m", "relative_rotation_deg"} <= err.keys()
    assert {"rms", "max"} == set(err["rotation_deg"])
    assert "converged" in stdout


def test_simulate_broken_edge_reports_the_drift(
    run_cli: Callable[..., tuple[int, str, str]], scenario_file: Callable[..., Path], tmp_path: Path
) -> None:
    scenario = scenario_file("paper-ring", agents=5, seed=1)
    out = tmp_path / "broken.json"
    code, stdout, _ = run_cli("simulate", scenario, "--mode", "translation", "--consistency", "broken-edge",
                              "--steps", "300", "--json", out)
    assert code == 4  # inconsistent measurements
    doc = _read(out)
    assert doc["converged"] is False and "inconsistent" in doc["diagnosis"]
    predicted, measured = np.array(doc["drift"]["t"]), np.array(doc["drift"]["measured_t"])
    assert np.linalg.norm(predicted - measured) < 0.01 * np.linalg.norm(predicted)
    assert doc["drift"]["x"] is None
    assert doc["consistency"]["minimal_violation_t"] > 1e-3
    assert "inconsistent measurements" in stdout


def test_simulate_raw_async_and_options(
    run_cli: Callable[..., tuple[int, str, str]], scenario_file: Callable[..., Path], tmp_path: Path
) -> None:
    scenario = scenario_file("paper-ring", agents=5, seed=2)
    out = tmp_path / "raw.json"
    code, _, _ = run_cli("simulate", scenario, "--consistency", "raw", "--steps", "200", "--json", out)
    assert code == 4
    doc = _read(out)
    assert doc["translation_law"] == "3a" and doc["drift"]["t"] is not None
    out2 = tmp_path / "async.json"
    code, _, _ = run_cli("simulate", scenario, "--mode", "rotation", "--schedule", "async", "--drop", "0.1",
                         "--delay", "0.5", "--step-size", "0.2", "--tol", "1e-8", "--json", out2)
    assert code == 0
    doc = _read(out2)
    assert doc["schedule"] == "async" and doc["step_size"] == 0.2 and doc["distance_to_equilibrium"] < 1e-8


def test_simulate_errors_are_one_line(
    run_cli: Callable[..., tuple[int, str, str]], tmp_path: Path, scenario_file: Callable[..., Path]
) -> None:
    code, _, err = run_cli("simulate", tmp_path / "missing.json")
    assert code == 1 and err.count("\n") == 1 and "missing.json" in err
    scenario = scenario_file("paper-ring", agents=5, seed=0)
    code, _, err = run_cli("simulate", scenario, "--step-size", "-1")
    assert code == 2 and "argument --step-size: expected a number in (0, ∞), got -1" in err and err.count("\n") == 1


def test_figures_writes_both_pngs(
    run_cli: Callable[..., tuple[int, str, str]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from swarmpose.tools.plots import paper_figures

    monkeypatch.setattr(paper_figures, "DIVERGENCE_TIME", 10.0)
    monkeypatch.setattr(paper_figures, "CONVERGENCE_TIME", 3.0)
    code, stdout, _ = run_cli("figures", "--out-dir", tmp_path, "--seed", "1")
    assert code == 0
    for name in ("fig2.png", "fig3.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
        assert name in stdout
