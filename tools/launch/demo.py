"""``demo``: the consensus paper's §VI ring as local processes, with the live dashboard.

The consensus law converges to the Theorem 3 equilibrium of its measurement offsets, which in 3-D
is biased away from the truth (rotations do not commute, README "Consensus estimator"); the
gauss-newton estimator on the same ring reaches the maximum-likelihood estimate.  ``demo`` runs
either, and says how far each lands from the ring's ground truth.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from swarmpose.consensus.problem import build_problem
from swarmpose.problem.scenario import Scenario, save_scenario
from swarmpose.runtime.settings import AgentSettings
from swarmpose.tools.launch.spawn import SpawnOptions, spawn
from swarmpose.tools.observe.observer import Observer
from swarmpose.tools.scenarios import generators
from swarmpose.tools.simulation.consensus import error_to_truth, run_sync
from swarmpose.tools.verdicts import TeamResult

MAXIMUM_LIKELIHOOD_COMMAND = "swarmpose demo --estimator gauss-newton"


def demo_ring(agents: int = 5, seed: int = 1) -> Scenario:
    """The demo's team: a seeded ``agents``-agent paper ring (uniform orientations, the paper's noise)."""
    return generators.paper_ring(agents, seed=seed)


def demo(agents: int = 5, seed: int = 1, timeout_s: float = 60.0, dashboard: bool = True,
         on_tick: Sequence[Callable[[Observer], None]] = (), estimator: str = "consensus") -> TeamResult:
    """Spawn :func:`demo_ring` (pose mode) in namespace ``demo`` with ``estimator`` and observe it."""
    with tempfile.TemporaryDirectory(prefix="swarmpose-demo-") as tmp:
        path = Path(tmp) / "paper-ring.json"
        save_scenario(demo_ring(agents, seed), path)
        options = SpawnOptions(namespace="demo", logs=str(Path(tmp) / "logs"), timeout_s=timeout_s,
                               agent=AgentSettings(estimator=estimator))
        return spawn(str(path), options, dashboard=dashboard, on_tick=on_tick)


def consensus_equilibrium_error(agents: int = 5, seed: int = 1) -> dict[str, Any] | None:
    """Error to truth of the consensus law's equilibrium on :func:`demo_ring` (in-process, synchronous)."""
    scenario = demo_ring(agents, seed)
    problem = build_problem(scenario)
    run = run_sync(problem, tol=1e-9)
    return error_to_truth(problem, run.t, run.x, scenario.measurements)


def _errors(err: dict[str, Any]) -> tuple[float, float, float]:
    return (err["rotation_deg"]["rms"], err["translation_m"]["rms"], err["relative_rotation_deg"]["rms"])


def truth_lines(report: dict[str, Any], consensus: dict[str, Any] | None = None) -> list[str]:
    """What the demo says after its summary line about the estimate's error to the ring's truth.

    A consensus run: the errors, what they mean, and the command of the maximum-likelihood answer.
    A gauss-newton run (``consensus``: :func:`consensus_equilibrium_error`): both side by side.
    """
    err = report.get("error_to_truth")
    if not err:
        return []
    noise = err["measurement_relative_rotation_deg"]["rms"]
    if report.get("estimator") != "gauss-newton":
        rot, trans, edge = _errors(err)
        return [f"error to truth (RMS, aligned): rotation {rot:.1f}°, translation {trans:.2f} m, edge-wise "
                f"relative rotation {edge:.1f}° (measurement noise {noise:.1f}°)",
                "the consensus law converged to the Theorem 3 equilibrium of its measurement offsets, which in "
                "3-D is biased (rotations do not commute): it is not the maximum-likelihood estimate; "
                f"`{MAXIMUM_LIKELIHOOD_COMMAND}` runs the distributed maximum-likelihood estimator on this ring"]
    rows = [("gauss-newton (maximum likelihood)", err)]
    if consensus is not None:
        rows.insert(0, ("consensus equilibrium (simulated)", consensus))
    lines = [f"{'error to truth (RMS, aligned)':<36}{'rotation':>10}{'translation':>13}{'edge-wise rotation':>20}"]
    for label, errors in rows:
        rot, trans, edge = _errors(errors)
        lines.append(f"{label:<36}{rot:>9.1f}°{trans:>11.2f} m{edge:>19.1f}°")
    lines.append(f"{'measurement noise (edge-wise)':<36}{'':>10}{'':>13}{noise:>19.1f}°")
    return lines
