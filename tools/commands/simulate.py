"""``swarmpose simulate SCENARIO``: run the consensus estimator in-process and judge it by Theorem 3.

Exit codes: 0 converged; 2 inconsistent measurements or diverged; 3 not converged within
``--steps`` (consistent, just slow).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from swarmpose.consensus.law import MODES, TRANSLATION_LAWS
from swarmpose.consensus.consistency import CONSISTENCY_OPTIONS
from swarmpose.runtime.families import GN_METHODS
from swarmpose.problem.graph import PoseGraph
from swarmpose.problem.scenario import load_scenario
from swarmpose.tools.simulation.consensus import (
    SCHEDULES, AsyncOptions, Problem, Run, build_problem, consistency_report, drift_report, error_to_truth, run_async,
    run_sync,
)
from swarmpose.tools.simulation.reports import gauss_newton_report, two_level_report
from swarmpose.tools.simulation.gauss_newton import SCHEDULES as GN_SCHEDULES

EXIT_CONVERGED, EXIT_INCONSISTENT, EXIT_NOT_CONVERGED = 0, 2, 3
HISTORY_SAMPLES = 200


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="run the consensus estimator in-process (sync or async) against Theorem 3")
    p.add_argument("scenario", help="scenario .json file")
    p.add_argument("--mode", choices=MODES, default="pose",
                   help="translation: rotations known, law (4); rotation: (3b); pose: (3b) with the translation law")
    p.add_argument("--consistency", choices=CONSISTENCY_OPTIONS, default="pairwise",
                   help="raw: measurements as measured; pairwise: (19)/(20); broken-edge: pairwise, then agent 0's "
                        "measurement of its first neighbour +2.5%% (§VI)")
    p.add_argument("--translation-law", choices=TRANSLATION_LAWS, default=None,
                   help="21: pairwise-consistent law (21) (default); 3a: law (3a) with (20) "
                        "(default under --consistency raw, with the raw measurements)")
    p.add_argument("--schedule", choices=SCHEDULES, default="sync")
    p.add_argument("--steps", type=int, default=10000, metavar="N",
                   help="maximum iterations (sync: steps; async: time units, ~one update per agent each)")
    p.add_argument("--tol", type=float, default=1e-9, help="relative distance to the equilibrium that counts as converged")
    p.add_argument("--step-size", type=float, default=None, metavar="EPS", help="Euler step ε (default 1/(2·d_max))")
    p.add_argument("--json", default=None, metavar="PATH", help="write the full report as JSON")
    g = p.add_argument_group("gauss-newton estimator (robot-trajectory agents, docs/distributed.md)")
    g.add_argument("--estimator", choices=["consensus", "gauss-newton"], default="consensus")
    g.add_argument("--gn-schedule", choices=GN_SCHEDULES, default="gauss-seidel",
                   help="order of the block updates (asynchronous: random order, stale values)")
    g.add_argument("--gn-init", choices=["chordal", "given"], default="chordal")
    g.add_argument("--gn-method", choices=GN_METHODS, default="block",
                   help="block updates (--gn-schedule applies) or two-level: lock-step PS with two-level CG "
                        "(--drop applies)")
    g.add_argument("--gap", type=float, default=1e-6, help="converged when the relative cost gap is below GAP")
    a = p.add_argument_group("asynchronous schedule")
    a.add_argument("--rate-spread", type=float, default=0.2, metavar="S", help="agent rates uniform in [1-S, 1+S]")
    a.add_argument("--jitter", type=float, default=0.2, metavar="J", help="each update interval × U[1-J, 1+J]")
    a.add_argument("--drop", type=float, default=0.0, metavar="P", help="message drop probability")
    a.add_argument("--delay", type=float, default=0.0, metavar="D", help="mean message delay, in update periods")
    a.add_argument("--seed", type=int, default=0, help="seed of the asynchronous schedule")
    p.set_defaults(func=_run)


def _estimates(t: np.ndarray, x: np.ndarray) -> list[dict[str, Any]]:
    return [{"id": k, "t": t[k].tolist(), "x": x[k].tolist()} for k in range(len(t))]


def _sampled_history(run: Run) -> dict[str, list[float]]:
    hist = run.history
    if len(hist) > HISTORY_SAMPLES:
        idx = np.unique(np.linspace(0, len(hist) - 1, HISTORY_SAMPLES).round().astype(int))
        hist = [hist[k] for k in idx]
    return {"iteration": [int(k) for k, _ in hist],
            "log10_distance": [math.log10(max(d, 1e-300)) for _, d in hist]}


def diagnosis(run: Run, steps: int) -> str:
    """One line: converged, inconsistent (with the drift), diverged, or just not converged yet."""
    ev = run.final
    if run.converged:
        return f"converged: relative distance {ev.distance:.2e} after {run.iterations} iterations"
    if not ev.consistent:
        drift = drift_report(run) or {}
        parts = [f"{k} {np.linalg.norm(drift[k]):.3g}/step" for k in ("t", "x") if drift.get(k) is not None]
        return "inconsistent measurements (not minimally consistent): no equilibrium, the mean drifts by " + ", ".join(parts)
    if run.diverged:
        return "diverged: an estimate became non-finite or left 𝕊_2π (‖x̂_i‖ ≥ 2π)"
    return f"not converged within {steps} iterations: relative distance {ev.distance:.2e}"


def report(problem: Problem, run: Run, scenario_path: str, steps: int, measurements: PoseGraph) -> dict[str, Any]:
    """The JSON document of ``simulate``."""
    ev = run.final
    return {
        "scenario": scenario_path,
        "mode": problem.mode,
        "consistency_option": problem.consistency,
        "translation_law": None if problem.mode == "rotation" else problem.law,
        "schedule": run.schedule,
        "step_size": run.eps,
        "converged": bool(run.converged),
        "diverged": bool(run.diverged),
        "diagnosis": diagnosis(run, steps),
        "iterations": run.iterations,
        "updates": run.updates,
        "seconds": run.seconds,
        "distance_to_equilibrium": ev.distance,
        "distance_t": ev.distance_t,
        "distance_x": ev.distance_x,
        "distance_t_to_set": ev.distance_t_set,
        "equilibrium_kind": {
            "t": None if problem.mode == "rotation" else ("point" if run.schedule == "sync" else "set"),
            "x": None if problem.mode == "translation" else "set",
        },
        "history": _sampled_history(run),
        "consistency": consistency_report(problem, ev),
        "drift": drift_report(run),
        "estimates": _estimates(run.t, run.x),
        "equilibrium": _estimates(ev.t_eq, ev.x_eq),
        "error_to_truth": error_to_truth(problem, run.t, run.x, measurements),
    }


def _async_options(args: argparse.Namespace) -> AsyncOptions:
    """The asynchronous schedule's event model (rates, jitter, drops, delays) from the flags."""
    return AsyncOptions(rate_spread=args.rate_spread, jitter=args.jitter, drop=args.drop, delay=args.delay,
                        seed=args.seed)


def _run_two_level(args: argparse.Namespace, scenario) -> int:
    doc = two_level_report(scenario, init=args.gn_init, gap=args.gap, drop=args.drop, seed=args.seed)
    if args.json:
        Path(args.json).write_text(json.dumps(doc, indent=1) + "\n")
    print(f"gauss-newton (two-level): {'converged' if doc['converged'] else 'not converged'} after "
          f"{doc['gauss_newton_steps']} Gauss–Newton steps, {doc['cg_iterations']} CG iterations, {doc['hops']} hops, "
          f"cost {doc['cost']:.10g} vs centralized {doc['cost_centralized']:.10g} "
          f"(relative gap {doc['relative_gap']:.2e})")
    return EXIT_CONVERGED if doc["converged"] else EXIT_NOT_CONVERGED


def _run_gauss_newton(args: argparse.Namespace, scenario) -> int:
    if args.gn_method == "two-level":
        return _run_two_level(args, scenario)
    doc = gauss_newton_report(scenario, schedule=args.gn_schedule, init=args.gn_init, max_rounds=args.steps,
                              gap=args.gap, async_options=_async_options(args))
    if args.json:
        Path(args.json).write_text(json.dumps(doc, indent=1) + "\n")
    print(f"gauss-newton ({doc['schedule']}): {'converged' if doc['converged'] else 'not converged'} after "
          f"{doc['rounds']} rounds, cost {doc['cost']:.10g} vs centralized {doc['cost_centralized']:.10g} "
          f"(relative gap {doc['relative_gap']:.2e})")
    return EXIT_CONVERGED if doc["converged"] else EXIT_NOT_CONVERGED


def _run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if args.estimator == "gauss-newton":
        return _run_gauss_newton(args, scenario)
    problem = build_problem(scenario, args.mode, args.consistency, args.translation_law)
    if args.schedule == "sync":
        run = run_sync(problem, args.step_size, args.steps, args.tol)
    else:
        run = run_async(problem, args.step_size, args.steps, args.tol, _async_options(args))
    doc = report(problem, run, args.scenario, args.steps, scenario.measurements)
    if args.json:
        Path(args.json).write_text(json.dumps(doc, indent=1) + "\n")
    _print_summary(doc)
    if run.converged:
        return EXIT_CONVERGED
    if run.diverged or not run.final.consistent:
        return EXIT_INCONSISTENT
    return EXIT_NOT_CONVERGED


def _print_summary(doc: dict[str, Any]) -> None:
    c = doc["consistency"]
    law = f", law ({doc['translation_law']})" if doc["translation_law"] else ""
    print(f"{doc['scenario']}: {doc['mode']} mode{law}, {doc['consistency_option']} measurements, "
          f"{doc['schedule']} schedule, ε = {doc['step_size']:.4g}")
    print(f"  {doc['diagnosis']} ({doc['seconds']:.2f} s)")
    print(f"  minimal consistency of the offsets: ‖Σδ_t‖ = {c['minimal_violation_t']:.3g}, "
          f"‖Σδ_x‖ = {c['minimal_violation_x']:.3g}")
    err = doc["error_to_truth"]
    if err is not None:
        print(f"  error to truth (aligned): rotation RMS {err['rotation_deg']['rms']:.3g}°, translation RMS "
              f"{err['translation_m']['rms']:.3g} m; edge-wise relative rotation RMS "
              f"{err['relative_rotation_deg']['rms']:.3g}° (measurements {err['measurement_relative_rotation_deg']['rms']:.3g}°)")
