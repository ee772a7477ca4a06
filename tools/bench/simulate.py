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

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from swarmpose.problem.graph import laplacian_extremes
from swarmpose.tools.scenarios.generators import PAPER_NOISE_R_DEG, PAPER_NOISE_T, paper_ring, random_geometric
from swarmpose.tools.simulation.consensus import build_problem, error_to_truth, run_sync


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="consensus simulator: 1000-agent scale run, or error-to-truth table")
    p.add_argument("study", choices=["scale", "accuracy"])
    p.add_argument("--agents", type=int, default=1000, help="scale: number of agents")
    p.add_argument("--seed", type=int, default=0, help="scale: scenario seed")
    p.add_argument("--spread", type=float, default=20.0, metavar="DEG",
                   help="scale: orientations within DEG of a common frame for rotation/pose (0 = uniform)")
    p.add_argument("--modes", default="translation,rotation,pose", help="scale: comma-separated modes")
    p.add_argument("--tol", type=float, default=1e-6, help="scale: relative distance to reach")
    p.add_argument("--steps", type=int, default=20000, help="scale: iteration budget")
    p.add_argument("--seeds", type=int, default=20, help="accuracy: seeds per row")
    p.add_argument("--json", default=None, metavar="PATH")
    p.set_defaults(func=_run)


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
                med = {key: float(np.median([e[key]["rms"] for e in errs]))
                       for key in ("rotation_deg", "translation_m", "relative_rotation_deg", "relative_translation_m",
                                   "measurement_relative_rotation_deg", "measurement_relative_translation_m")}
                rows.append({"noise": noise_name, "orientations": "uniform" if spread is None else "±20°",
                             "initial_x": start, "converged": f"{converged}/{seeds}", **med})
    return rows


def _run(args: argparse.Namespace) -> int:
    if args.study == "scale":
        modes = [m.strip() for m in args.modes.split(",") if m.strip()]
        doc: Any = scale(args.agents, args.seed, args.spread or None, modes, args.tol, args.steps)
        for r in doc["runs"]:
            print(f"{r['mode']:>11}: {'converged' if r['converged'] else 'NOT converged'} to {r['distance']:.2e} "
                  f"in {r['iterations']} iterations, {r['seconds']:.1f} s (setup {r['setup_seconds']:.1f} s; "
                  f"ε = {r['step_size']:.4g}, λ₂ = {r['lambda2']:.3g}, λmax = {r['lambda_max']:.3g}, "
                  f"predicted ≈ {r['predicted_iterations']:.0f})")
    else:
        doc = accuracy(args.seeds)
        print("noise  orientations  x̂(0)   converged  rot°    trans m  rel-rot°  meas rel-rot°")
        for r in doc:
            print(f"{r['noise']:<6} {r['orientations']:<13} {r['initial_x']:<6} {r['converged']:>9}  "
                  f"{r['rotation_deg']:<7.3g} {r['translation_m']:<8.3g} {r['relative_rotation_deg']:<9.3g} "
                  f"{r['measurement_relative_rotation_deg']:.3g}")
    if args.json:
        Path(args.json).write_text(json.dumps(doc, indent=1) + "\n")
    return 0
