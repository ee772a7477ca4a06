"""``swarmpose bench simulate scale|accuracy``: the consensus estimator's figures for docs/consensus.md.

* ``scale`` — synchronous runs on a random-geometric scenario (default 1000 agents) to a
  relative distance ``--tol`` (default 1e-6): iterations, seconds, and the graph's λ₂, λmax
  and d_max that set the rate (about ``ln(1/tol)/(ε λ₂)`` iterations with ``ε = 1/(2 d_max)``).
* ``accuracy`` — error to ground truth of the converged pose estimate on the 5-agent paper
  ring over ``--seeds`` seeds, at zero noise and at the paper's noise, with uniformly random
  orientations and with orientations within ±20° of a common frame, starting from the
  paper's random x̂(0) and from x̂(0) = 0.  Medians over seeds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarmpose.consensus.problem import build_problem
from swarmpose.problem.graph import laplacian_extremes
from swarmpose.runtime.arguments import positive, positive_int
from swarmpose.runtime.flags import flag
from swarmpose.tools.scenarios.generators import PAPER_NOISE_R_DEG, PAPER_NOISE_T, paper_ring, random_geometric
from swarmpose.tools.simulation.consensus import error_to_truth, run_sync

STUDIES = ("scale", "accuracy")


@dataclass(frozen=True)
class SimulateBench:
    """``bench simulate``: the scale run's team and stopping rule, and the accuracy table's seeds."""

    agents: int = flag(1000, "--agents", "scale: number of agents", parse=positive_int)
    seed: int = flag(0, "--seed", "scale: scenario seed")
    spread: float = flag(20.0, "--spread", "scale: orientations within DEG of a common frame for rotation/pose "
                         "(0 = uniform)", metavar="DEG")
    modes: str = flag("translation,rotation,pose", "--modes", "scale: comma-separated modes")
    tol: float = flag(1e-6, "--tol", "scale: relative distance to reach", parse=positive)
    steps: int = flag(20000, "--steps", "scale: iteration budget", parse=positive_int)
    seeds: int = flag(20, "--seeds", "accuracy: seeds per row", parse=positive_int)


def scale(agents: int, seed: int, spread: float | None, modes: list[str], tol: float, steps: int) -> dict[str, Any]:
    """One synchronous run per mode; translation mode always uses uniform orientations."""
    out: dict[str, Any] = {"agents": agents, "seed": seed, "tol": tol, "runs": []}
    for mode in modes:
        spread_mode = None if mode == "translation" else spread
        scenario = random_geometric(agents, seed=seed, spread_deg=spread_mode)
        start = time.perf_counter()
        problem = build_problem(scenario, mode, "pairwise")
        setup = time.perf_counter() - start
        lam2, lam_max = laplacian_extremes(problem.equilibrium.laplacian)
        run = run_sync(problem, steps=steps, tol=tol)
        out["runs"].append({
            "mode": mode, "spread_deg": spread_mode, "converged": run.converged, "iterations": run.iterations,
            "seconds": run.seconds, "setup_seconds": setup, "distance": run.final.distance, "step_size": run.eps,
            "edges": int(len(problem.stacked.edges)), "degree_max": int(problem.stacked.degrees.max()),
            "lambda2": lam2, "lambda_max": lam_max,
            "predicted_iterations": float(np.log(1.0 / tol) / (run.eps * lam2)),
        })
    return out


def _rms(error: dict[str, Any] | None, key: str) -> float:
    """The RMS of one statistic of an :func:`error_to_truth` (paper-ring scenarios have their truth)."""
    assert error is not None
    return float(error[key]["rms"])


def accuracy(seeds: int) -> list[dict[str, Any]]:
    """Medians over seeds of the error to truth, per noise × orientation spread × start."""
    rows = []
    for noise_name, noise_t, noise_r in (("zero", 0.0, 0.0), ("paper", PAPER_NOISE_T, PAPER_NOISE_R_DEG)):
        for spread in (None, 20.0):
            for start in ("paper", "zero"):
                errs, converged = [], 0
                for seed in range(seeds):
                    scenario = paper_ring(5, seed=seed, noise_t=noise_t, noise_r_deg=noise_r, spread_deg=spread)
                    if start == "zero":
                        scenario.initial_x[:] = 0.0
                    problem = build_problem(scenario, "pose", "pairwise")
                    run = run_sync(problem, steps=5000, tol=1e-10)
                    converged += int(run.converged)
                    errs.append(error_to_truth(problem, run.t, run.x, scenario.measurements))
                med = {key: float(np.median([_rms(e, key) for e in errs]))
                       for key in ("rotation_deg", "translation_m", "relative_rotation_deg", "relative_translation_m",
                                   "measurement_relative_rotation_deg", "measurement_relative_translation_m")}
                rows.append({"noise": noise_name, "orientations": "uniform" if spread is None else "±20°",
                             "initial_x": start, "converged": f"{converged}/{seeds}", **med})
    return rows


def bench_simulate(study: str, options: SimulateBench) -> Any:
    """The ``scale`` runs (a dict) or the ``accuracy`` table (a list of rows)."""
    if study == "scale":
        modes = [m.strip() for m in options.modes.split(",") if m.strip()]
        return scale(options.agents, options.seed, options.spread or None, modes, options.tol, options.steps)
    return accuracy(options.seeds)
