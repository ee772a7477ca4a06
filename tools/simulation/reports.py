"""The JSON report of ``swarmpose simulate SCENARIO --estimator gauss-newton`` (:func:`gauss_newton_report`).

The team is judged by the relative gap ``(f − f*)/f*`` of its SE-Sync cost to the centralized
optimum f* that RS+PS (:func:`swarmpose.pgo.pipeline.solve`) reaches on the same non-derived
measurements, and — when the scenario has ground truth — by the frame-free errors of
:func:`swarmpose.tools.simulation.consensus.error_to_truth`, given for the centralized solution too.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import replace
from typing import Any

import numpy as np

from swarmpose.consensus.consistency import rotation_log
from swarmpose.gauss_newton.block.agent import RELAXATION, SOR_RELAXATION, AgentOptions
from swarmpose.pgo.pipeline import solve
from swarmpose.problem.scenario import Scenario
from swarmpose.tools.simulation.consensus import AsyncOptions, build_problem, error_to_truth
from swarmpose.tools.simulation.gauss_newton import GAP_TOLERANCE, MAX_ROUNDS, build_team, simulate
from swarmpose.tools.simulation.two_level import simulate_two_level

# ω per schedule (swarmpose.gauss_newton.block.agent): block SOR where every update sees current values, 1 where
# values may be stale, ½ for synchronous updates.
SCHEDULE_RELAXATION = {"gauss-seidel": SOR_RELAXATION, "async": RELAXATION, "jacobi": 0.5}
HISTORY_SAMPLES = 200


def _errors(scenario: Scenario, t: np.ndarray, R: np.ndarray) -> dict[str, object] | None:
    """:func:`swarmpose.tools.simulation.consensus.error_to_truth` (pose-level metrics: the owner map plays no part)."""
    if scenario.truth_t is None or scenario.truth_R is None:
        return None
    return error_to_truth(build_problem(replace(scenario, owner=None)), t, rotation_log(R), scenario.measurements)


def _history(costs: list[float]) -> dict[str, list]:
    rounds = np.arange(len(costs))
    if len(costs) > HISTORY_SAMPLES:
        rounds = np.unique(np.linspace(0, len(costs) - 1, HISTORY_SAMPLES).round().astype(int))
    return {"rounds": rounds.tolist(), "cost": [costs[k] for k in rounds]}


def gauss_newton_report(scenario: Scenario, schedule: str = "gauss-seidel", init: str = "chordal",
                        max_rounds: int = MAX_ROUNDS, gap: float = GAP_TOLERANCE, relaxation: float | None = None,
                        async_options: AsyncOptions = AsyncOptions()) -> dict[str, Any]:
    """Simulate the ``gauss-newton`` team of ``scenario`` (:func:`swarmpose.tools.simulation.gauss_newton.simulate`) until
    its relative gap to the centralized RS+PS cost is ≤ ``gap`` or for ``max_rounds`` rounds.

    ``relaxation`` (ω) defaults to :data:`SCHEDULE_RELAXATION` of the schedule.  Keys: ``estimator,
    schedule, init, relaxation, converged, rounds, phase_from {phase: first round all agents
    had reached it}, updates, cost,
    cost_centralized, relative_gap, history {rounds, cost}, bytes_per_agent {mean, max},
    messages, cost_increases, seconds, seconds_centralized, estimates [{id, t, x}],
    error_to_truth, error_to_truth_centralized`` (the last two None without truth).
    """
    omega = SCHEDULE_RELAXATION.get(schedule, RELAXATION) if relaxation is None else relaxation
    team = build_team(scenario)
    mark = time.perf_counter()
    central = solve(team.graph, "rs+ps")
    central_s = time.perf_counter() - mark
    f_star = central.sesync.total
    run = simulate(team, schedule, AgentOptions(init=init, relaxation=omega), max_rounds, f_star, gap, async_options)
    x = rotation_log(run.R)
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
        "cost": run.cost,
        "cost_centralized": f_star,
        "relative_gap": (run.cost - f_star) / f_star if f_star > 0 else math.nan,
        "history": _history(run.costs),
        "bytes_per_agent": {"mean": float(run.bytes_sent.mean()), "max": int(run.bytes_sent.max())},
        "messages": run.messages,
        "cost_increases": run.increases,
        "seconds": run.seconds,
        "seconds_centralized": central_s,
        "estimates": [{"id": k, "t": run.t[k].tolist(), "x": x[k].tolist()} for k in range(scenario.n)],
        "error_to_truth": _errors(scenario, run.t, run.R),
        "error_to_truth_centralized": _errors(scenario, central.t, central.R),
    }


def two_level_report(scenario: Scenario, init: str = "chordal", gap: float = GAP_TOLERANCE, drop: float = 0.0,
                     seed: int = 0) -> dict[str, Any]:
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
    run = simulate_two_level(team, init, drop=drop, seed=seed)
    relative_gap = (run.cost - f_star) / f_star if f_star > 0 else math.nan
    x = rotation_log(run.R)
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
        "cost_increases": int(sum(b > a for a, b in zip(run.costs, run.costs[1:]))),
        "seconds": run.seconds,
        "seconds_centralized": central_s,
        "estimates": [{"id": k, "t": run.t[k].tolist(), "x": x[k].tolist()} for k in range(scenario.n)],
        "error_to_truth": _errors(scenario, run.t, run.R),
        "error_to_truth_centralized": _errors(scenario, central.t, central.R),
    }
