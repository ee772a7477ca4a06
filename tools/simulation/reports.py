"""The JSON reports of ``swarmpose simulate``: one builder per estimator (and method).

* :func:`consensus_report` — a consensus run judged by Theorem 3 (distances, consistency, drift);
* :func:`gauss_newton_report`, :func:`two_level_report` — a gauss-newton team judged by the relative
  gap ``(f − f*)/f*`` of its SE-Sync cost to the centralized optimum f* that RS+PS
  (:func:`swarmpose.pgo.pipeline.solve`) reaches on the same non-derived measurements.

When the scenario has ground truth every report has the frame-free errors of
:func:`swarmpose.tools.evaluation.truth.pose_error_to_truth` (the gauss-newton ones for the
centralized solution too).
"""

from __future__ import annotations

import dataclasses
import math
import time
from itertools import pairwise
from typing import Any

import numpy as np

from swarmpose.consensus.problem import Problem
from swarmpose.gauss_newton.block.agent import RELAXATION, SOR_RELAXATION, BlockOptions
from swarmpose.gauss_newton.robust.agent import TeamRobust
from swarmpose.geometry import rotation
from swarmpose.pgo.cost import sesync_cost
from swarmpose.pgo.pipeline import solve
from swarmpose.pgo.robust import RobustOptions, RobustSolution, solve_robust, weighted_graph
from swarmpose.problem.graph import PoseGraph
from swarmpose.problem.local_graph import owners
from swarmpose.problem.scenario import Scenario
from swarmpose.tools.evaluation.truth import pose_error_to_truth
from swarmpose.tools.formats.poses import finite_pose_entries
from swarmpose.tools.simulation.consensus import (
    ProgressFn,
    Run,
    consistency_report,
    drift_report,
    error_to_truth,
)
from swarmpose.tools.simulation.events import AsyncOptions
from swarmpose.tools.simulation.gauss_newton import GAP_TOLERANCE, MAX_ROUNDS, GNRun, build_team, simulate
from swarmpose.tools.simulation.robust import robust_keys
from swarmpose.tools.simulation.two_level import simulate_two_level

# ω per schedule (swarmpose.gauss_newton.block.agent): block SOR where every update sees current values, 1 where
# values may be stale, ½ for synchronous updates.
SCHEDULE_RELAXATION = {"gauss-seidel": SOR_RELAXATION, "async": RELAXATION, "jacobi": 0.5}
HISTORY_SAMPLES = 200


def _errors(scenario: Scenario, t: np.ndarray, R: np.ndarray) -> dict[str, Any] | None:
    """Frame-free errors of poses ``(t, R)`` to the scenario's truth (None without truth)."""
    if scenario.truth_t is None or scenario.truth_R is None:
        return None
    return pose_error_to_truth(scenario.truth_t, scenario.truth_R, t, R, scenario.edges, scenario.measurements)


def _poses(scenario: Scenario, t: np.ndarray, R: np.ndarray) -> list[dict[str, Any]]:
    """The report's ``poses`` of a gauss-newton team (pose ids 0..n-1, owners from the scenario)."""
    return finite_pose_entries(np.arange(scenario.n), owners(scenario), t, R)


def _consensus_poses(run: Run) -> list[dict[str, Any]]:
    """The report's ``poses`` of a consensus team (pose k is agent k)."""
    ids = np.arange(len(run.t))
    with np.errstate(all="ignore"):
        R = rotation.exp(run.x)
    return finite_pose_entries(ids, ids, run.t, R)


def _history(costs: list[float]) -> dict[str, list]:
    rounds = np.arange(len(costs))
    if len(costs) > HISTORY_SAMPLES:
        rounds = np.unique(np.linspace(0, len(costs) - 1, HISTORY_SAMPLES).round().astype(int))
    return {"rounds": rounds.tolist(), "cost": [costs[k] for k in rounds]}


def gauss_newton_report(scenario: Scenario, schedule: str = "gauss-seidel", init: str = "chordal",
                        max_rounds: int = MAX_ROUNDS, gap: float = GAP_TOLERANCE, relaxation: float | None = None,
                        async_options: AsyncOptions = AsyncOptions(),
                        progress: ProgressFn | None = None, robust: RobustOptions | None = None) -> dict[str, Any]:
    """Simulate the ``gauss-newton`` team of ``scenario``
    (:func:`swarmpose.tools.simulation.gauss_newton.simulate`) until its relative gap to the
    centralized RS+PS cost is ≤ ``gap`` or for ``max_rounds`` rounds.

    ``relaxation`` (ω) defaults to :data:`SCHEDULE_RELAXATION` of the schedule.  Keys: ``estimator,
    schedule, init, relaxation, converged, rounds, phase_from {phase: first round all agents
    had reached it}, updates, cost,
    cost_centralized, relative_gap, history {rounds, cost}, bytes_per_agent {mean, max},
    messages, cost_increases, seconds, seconds_centralized, estimates [{id, t, x}],
    error_to_truth, error_to_truth_centralized`` (the last two None without truth).

    With ``robust`` (GNC-TLS, :mod:`swarmpose.gauss_newton.robust.agent`) the team runs until its
    GNC is done (``converged``) and the reference is :func:`swarmpose.pgo.robust.solve_robust`:
    ``cost`` and ``cost_centralized`` are of each one's weighted objective, and the report gains
    the keys of :func:`swarmpose.tools.simulation.robust.robust_keys` (``rejected``, ``weights``, ...).
    """
    omega = SCHEDULE_RELAXATION.get(schedule, RELAXATION) if relaxation is None else relaxation
    team = build_team(scenario)
    mark = time.perf_counter()
    fit = None if robust is None else solve_robust(team.graph, robust)
    central = solve(team.graph, "rs+ps") if fit is None else fit.solution
    central_s = time.perf_counter() - mark
    f_star = central.sesync.total
    team_robust = None if robust is None else TeamRobust(robust, len(team.locals))
    run = simulate(team, schedule, BlockOptions(init=init, relaxation=omega), max_rounds,
                   None if robust else f_star, gap, async_options, progress, team_robust)
    cost, extra = _robust_result(team.graph, run, fit)
    x = rotation.log(run.R)
    return {
        "estimator": "gauss-newton",
        "schedule": schedule,
        "async_options": dataclasses.asdict(async_options) if schedule == "async" else None,
        "init": init,
        "relaxation": omega,
        "converged": bool(run.converged),
        "rounds": run.rounds,
        "phase_from": run.phase_from,
        "updates": run.updates,
        "cost": cost,
        "cost_centralized": f_star,
        "relative_gap": (cost - f_star) / f_star if f_star > 0 else math.nan,
        "history": _history(run.costs),
        "bytes_per_agent": {"mean": float(run.bytes_sent.mean()), "max": int(run.bytes_sent.max())},
        "messages": run.messages,
        "cost_increases": run.increases,
        "seconds": run.seconds,
        "seconds_centralized": central_s,
        "estimates": _estimates(run.t, x),
        "poses": _poses(scenario, run.t, run.R),
        "error_to_truth": _errors(scenario, run.t, run.R),
        "error_to_truth_centralized": _errors(scenario, central.t, central.R),
        **extra,
    }


def _robust_result(graph: PoseGraph, run: GNRun, fit: RobustSolution | None) -> tuple[float, dict[str, Any]]:
    """The team's cost (of its weighted objective in a robust run) and the robust report keys."""
    if fit is None or run.robust_agents is None:
        return run.cost, {}
    extra = robust_keys(graph, run.robust_agents, fit)
    weights = np.nan_to_num(np.array(extra["weights"]))
    return float(sesync_cost(weighted_graph(graph, weights), run.t, run.R).total), extra


def two_level_report(scenario: Scenario, init: str = "chordal", gap: float = GAP_TOLERANCE, drop: float = 0.0,
                     seed: int = 0, progress: ProgressFn | None = None) -> dict[str, Any]:
    """Simulate the ``two-level`` method (:func:`swarmpose.tools.simulation.two_level.simulate_two_level`) to
    the end of its program, with ``drop`` of the messages lost.  Keys: ``estimator, method,
    converged (finished with a relative gap ≤ gap), hops, cg_iterations, solves [rotations,
    positions, each Gauss–Newton step], gauss_newton_steps, cost, cost_centralized,
    relative_gap, history {steps, cost}, bytes_per_agent {mean, max}, messages, cost_increases,
    seconds, seconds_centralized, estimates, error_to_truth, error_to_truth_centralized``."""
    team = build_team(scenario)
    mark = time.perf_counter()
    central = solve(team.graph, "rs+ps")
    central_s = time.perf_counter() - mark
    f_star = central.sesync.total
    run = simulate_two_level(team, init, drop=drop, seed=seed, progress=progress)
    relative_gap = (run.cost - f_star) / f_star if f_star > 0 else math.nan
    x = rotation.log(run.R)
    return {
        "estimator": "gauss-newton",
        "method": "two-level",
        "init": init,
        "drop": drop,
        "converged": bool(run.finished and relative_gap <= gap),
        "hops": run.hops,
        "cg_iterations": run.cg_iterations,
        "solves": run.solves,
        "gauss_newton_steps": run.outer,
        "cost": run.cost,
        "cost_centralized": f_star,
        "relative_gap": relative_gap,
        "history": {"steps": list(range(len(run.costs))), "cost": run.costs},
        "bytes_per_agent": {"mean": float(run.bytes_sent.mean()), "max": int(run.bytes_sent.max())},
        "messages": run.messages,
        "cost_increases": int(sum(b > a for a, b in pairwise(run.costs))),
        "seconds": run.seconds,
        "seconds_centralized": central_s,
        "estimates": _estimates(run.t, x),
        "poses": _poses(scenario, run.t, run.R),
        "error_to_truth": _errors(scenario, run.t, run.R),
        "error_to_truth_centralized": _errors(scenario, central.t, central.R),
    }



def _estimates(t: np.ndarray, x: np.ndarray) -> list[dict[str, Any]]:
    return [{"id": k, "t": t[k].tolist(), "x": x[k].tolist()} for k in range(len(t))]


def _sampled_history(run: Run) -> dict[str, list[Any]]:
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
        return ("inconsistent measurements (not minimally consistent): no equilibrium, the mean drifts by "
                + ", ".join(parts))
    if run.diverged:
        return "diverged: an estimate became non-finite or left 𝕊_2π (‖x̂_i‖ ≥ 2π)"
    return f"not converged within {steps} iterations: relative distance {ev.distance:.2e}"


def consensus_report(problem: Problem, run: Run, scenario_path: str, steps: int,
                     measurements: PoseGraph) -> dict[str, Any]:
    """The JSON document of a consensus ``simulate`` run."""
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
        "poses": _consensus_poses(run),
        "equilibrium": _estimates(ev.t_eq, ev.x_eq),
        "error_to_truth": error_to_truth(problem, run.t, run.x, measurements),
    }
