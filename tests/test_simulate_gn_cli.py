"""``swarmpose simulate --estimator gauss-newton``: the in-process team reaches the centralized cost."""

from __future__ import annotations

import json

import numpy as np

from swarmpose.problem.scenario import save_scenario
from swarmpose.tools.cli import main
from swarmpose.tools.scenarios import generators


def test_simulate_gauss_newton_reaches_the_centralized_cost(tmp_path, capsys):
    scenario = generators.grid(6, 4, seed=2, noise_t=0.05, noise_r_deg=2.0)
    scenario.owner = (np.arange(scenario.n) * 4 // scenario.n).astype(np.int64)
    path, out = tmp_path / "grid4.json", tmp_path / "report.json"
    save_scenario(scenario, path)
    code = main(["simulate", str(path), "--estimator", "gauss-newton", "--steps", "2000", "--json", str(out)])
    assert code == 0
    doc = json.loads(out.read_text())
    assert doc["estimator"] == "gauss-newton" and doc["converged"]
    assert doc["cost_centralized"] > 0 and abs(doc["cost"] - doc["cost_centralized"]) <= 1e-6 * doc["cost_centralized"]
    assert "relative gap" in capsys.readouterr().out


def test_simulate_gauss_newton_takes_the_asynchronous_event_model(tmp_path):
    """--gn-schedule async uses --delay/--drop/--seed: delayed, lossy updates still reach the cost,
    and the report says which event model ran."""
    scenario = generators.grid(6, 4, seed=2, noise_t=0.05, noise_r_deg=2.0)
    scenario.owner = (np.arange(scenario.n) * 4 // scenario.n).astype(np.int64)
    path, out = tmp_path / "grid4.json", tmp_path / "report.json"
    save_scenario(scenario, path)
    code = main(["simulate", str(path), "--estimator", "gauss-newton", "--gn-schedule", "async", "--delay", "0.5",
                 "--drop", "0.1", "--seed", "3", "--steps", "3000", "--json", str(out)])
    doc = json.loads(out.read_text())
    assert code == 0 and doc["converged"]
    assert doc["async_options"] == {"rate_spread": 0.2, "jitter": 0.2, "drop": 0.1, "delay": 0.5, "seed": 3}
    assert doc["relative_gap"] <= 1e-6
