"""``demo``: the consensus paper's §VI ring as local processes, with the live dashboard."""

from __future__ import annotations

import tempfile
from pathlib import Path

from swarmpose.problem.scenario import save_scenario
from swarmpose.tools.launch.spawn import SpawnOptions, spawn
from swarmpose.tools.scenarios import generators
from swarmpose.tools.verdicts import TeamResult


def demo(agents: int = 5, seed: int = 1, timeout_s: float = 60.0, dashboard: bool = True) -> TeamResult:
    """Spawn a seeded ``agents``-agent paper ring (pose mode) in namespace ``demo`` and observe it."""
    with tempfile.TemporaryDirectory(prefix="swarmpose-demo-") as tmp:
        path = Path(tmp) / "paper-ring.json"
        save_scenario(generators.paper_ring(agents, seed=seed), path)
        options = SpawnOptions(namespace="demo", logs=str(Path(tmp) / "logs"), timeout_s=timeout_s)
        return spawn(str(path), options, dashboard=dashboard)


def truth_line(report: dict) -> str | None:
    """The demo's second summary line: the converged estimate's error to the ring's ground truth."""
    err = report.get("error_to_truth")
    if not err:
        return None
    return (f"error to truth (RMS, frame-free): rotation {err['rotation_deg']['rms']:.1f}°, "
            f"translation {err['translation_m']['rms']:.2f} m, edge-wise relative rotation "
            f"{err['relative_rotation_deg']['rms']:.1f}° (measurement noise "
            f"{err['measurement_relative_rotation_deg']['rms']:.1f}°: the axis-angle consensus bias, see README)")
