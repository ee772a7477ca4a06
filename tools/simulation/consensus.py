"""In-process simulator of the consensus estimator: synchronous and asynchronous schedules.

Both schedules run the per-agent law of :mod:`swarmpose.consensus.law` on the per-agent data of
:func:`swarmpose.consensus.law.build_local`, the reference the distributed runtime is compared with:

* ``sync``: every agent steps from the same state (one iteration = one step of all
  agents).  The default path is the vectorised :class:`~swarmpose.consensus.law.StackedMeasurements`
  law, equal to the per-agent one to rounding (tested); ``per_agent=True`` calls
  :func:`swarmpose.consensus.law.step` agent by agent.
* ``async``: the event simulation of :mod:`swarmpose.tools.simulation.events` (agent rates,
  jitter, drops, delays); each update uses the latest values an agent has *received* from its
  neighbours and sends its new estimate to each (late messages never overwrite newer ones).
  One iteration = one time unit, about one update per agent.

Convergence is measured against Theorem 3 (:func:`swarmpose.consensus.problem.evaluate`) at every
iteration.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarmpose.consensus.consistency import global_violation, pairwise_violation
from swarmpose.consensus.equilibrium import drift, is_minimally_consistent, minimal_violation
from swarmpose.consensus.law import step
from swarmpose.consensus.problem import Evaluation, Problem, evaluate
from swarmpose.errors import SwarmposeError
from swarmpose.geometry import rotation
from swarmpose.problem.graph import PoseGraph
from swarmpose.tools.evaluation.truth import pose_error_to_truth
from swarmpose.tools.simulation.events import DELIVER, AsyncOptions, AsyncSchedule

SCHEDULES = ("sync", "async")
TWO_PI = 2.0 * np.pi
CHECK_EVERY_STEP_MAX_N = 200


@dataclass
class Run:
    """Outcome of a simulation."""

    schedule: str
    eps: float
    t: np.ndarray
    x: np.ndarray
    iterations: int
    updates: int
    converged: bool
    diverged: bool
    final: Evaluation
    seconds: float
    history: list[tuple[int, float]] = field(default_factory=list)
    mean_t: list[np.ndarray] = field(default_factory=list)
    mean_x: list[np.ndarray] = field(default_factory=list)
    trajectory_t: list[np.ndarray] = field(default_factory=list)
    trajectory_x: list[np.ndarray] = field(default_factory=list)

    def measured_drift(self, window: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Mean displacement per iteration over the last ``window`` iterations (default: last half)."""
        k = len(self.mean_t) - 1
        w = max(1, k // 2) if window is None else min(window, k)
        if k < 1:
            return np.zeros_like(self.t[0]), np.zeros_like(self.x[0])
        return (self.mean_t[-1] - self.mean_t[-1 - w]) / w, (self.mean_x[-1] - self.mean_x[-1 - w]) / w


def _left_domain(x: np.ndarray) -> bool:
    """Non-finite estimate, or a 3-D rotation vector outside 𝕊_2π where L_x is singular."""
    if not np.all(np.isfinite(x)):
        return True
    return x.shape[1] == 3 and bool(np.linalg.norm(x, axis=1).max() >= TWO_PI)


# Reports how a run goes, now and then: text for a progress line (swarmpose.tools.progress).
ProgressFn = Callable[[str], None]


class _Recorder:
    def __init__(self, problem: Problem, tol: float, mean_preserving: bool, record: bool,
                 progress: ProgressFn | None = None) -> None:
        self.problem, self.tol, self.mean_preserving, self.record = problem, tol, mean_preserving, record
        self.progress = progress
        self.history: list[tuple[int, float]] = []
        self.mean_t: list[np.ndarray] = []
        self.mean_x: list[np.ndarray] = []
        self.traj_t: list[np.ndarray] = []
        self.traj_x: list[np.ndarray] = []
        self.last: Evaluation | None = None

    def observe(self, k: int, t: np.ndarray, x: np.ndarray) -> tuple[bool, bool]:
        """Record iteration k; returns (converged, diverged)."""
        if not np.all(np.isfinite(t)) or _left_domain(x):
            return False, True
        ev = evaluate(self.problem, t, x, self.mean_preserving)
        self.last = ev
        self.history.append((k, ev.distance))
        if self.progress is not None:
            self.progress(f"iteration {k}: relative distance {ev.distance:.2e}")
        self.mean_t.append(t.mean(axis=0))
        self.mean_x.append(x.mean(axis=0))
        if self.record:
            self.traj_t.append(t.copy())
            self.traj_x.append(x.copy())
        return ev.consistent and ev.distance <= self.tol, False

    def finish(self, schedule: str, eps: float, t: np.ndarray, x: np.ndarray, k: int, updates: int,
               converged: bool, diverged: bool, start: float) -> Run:
        assert self.last is not None
        return Run(schedule=schedule, eps=eps, t=t, x=x, iterations=k, updates=updates, converged=converged,
                   diverged=diverged, final=self.last, seconds=time.perf_counter() - start, history=self.history,
                   mean_t=self.mean_t, mean_x=self.mean_x, trajectory_t=self.traj_t, trajectory_x=self.traj_x)


def _per_agent_step(problem: Problem, t: np.ndarray, x: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    t_new, x_new = np.empty_like(t), np.empty_like(x)
    for loc in problem.locals:
        i, nb = loc.agent, loc.neighbours
        t_new[i], x_new[i] = step(loc, t[i], x[i], t[nb], x[nb], eps, problem.mode, problem.law)
    return t_new, x_new


def run_sync(problem: Problem, eps: float | None = None, steps: int = 10000, tol: float = 1e-9,
             per_agent: bool = False, record: bool = False, check_every: int | None = None,
             progress: ProgressFn | None = None) -> Run:
    """Synchronous Euler iteration until the relative distance to Theorem 3 is ≤ ``tol``.

    The distance is evaluated every ``check_every`` steps (default: every step up to
    :data:`CHECK_EVERY_STEP_MAX_N` agents, every 10th beyond, where the evaluation — a
    sparse solve — costs about as much as a step).
    """
    eps = problem.default_step_size() if eps is None else eps
    _check_run(eps, steps, tol)
    if check_every is None:
        check_every = 1 if problem.n <= CHECK_EVERY_STEP_MAX_N else 10
    start = time.perf_counter()
    rec = _Recorder(problem, tol, True, record, progress)
    t, x = problem.t0.copy(), problem.x0.copy()
    converged, diverged = rec.observe(0, t, x)
    k = 0
    while not (converged or diverged) and k < steps:
        if per_agent:
            t, x = _per_agent_step(problem, t, x, eps)
        else:
            t, x = problem.stacked.step(t, x, eps, problem.mode, problem.law)
        k += 1
        if k % check_every == 0 or k == steps:
            converged, diverged = rec.observe(k, t, x)
    return rec.finish("sync", eps, t, x, k, k * problem.n, converged, diverged, start)


def run_async(problem: Problem, eps: float | None = None, steps: int = 10000, tol: float = 1e-9,
              options: AsyncOptions = AsyncOptions(), record: bool = False,
              progress: ProgressFn | None = None) -> Run:
    """Asynchronous event simulation (:mod:`.events`) for up to ``steps`` time units: each update uses
    the latest values an agent has *received* from its neighbours (late messages never overwrite
    newer ones) and sends its new estimate to each neighbour."""
    eps = problem.default_step_size() if eps is None else eps
    _check_run(eps, steps, tol)
    start = time.perf_counter()
    team = _AsyncTeam(problem)
    schedule = AsyncSchedule(options, problem.n)
    rec = _Recorder(problem, tol, False, record, progress)
    converged, diverged = rec.observe(0, team.t, team.x)
    k, updates = 0, 0
    while not (converged or diverged) and k < steps:
        now, kind, who, payload = schedule.pop()
        while now > k + 1 and not (converged or diverged) and k < steps:
            k += 1
            converged, diverged = rec.observe(k, team.t, team.x)
        if converged or diverged or k >= steps:
            break
        if kind == DELIVER:
            team.deliver(who, *payload)
            continue
        team.update(who, eps)
        updates += 1
        for j in team.locals[who].neighbours.tolist():
            message = (who, now, team.t[who].copy(), team.x[who].copy())
            if schedule.send(now, j, message):
                team.deliver(j, *message)
        schedule.wake_again(now, who)
    return rec.finish("async", eps, team.t, team.x, k, updates, converged, diverged, start)


class _AsyncTeam:
    """Every agent's estimate and what it has received from each neighbour (value and send time)."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self.locals = sorted(problem.locals, key=lambda loc: loc.agent)
        self.t, self.x = problem.t0.copy(), problem.x0.copy()
        self.view_t = [self.t[loc.neighbours].copy() for loc in self.locals]
        self.view_x = [self.x[loc.neighbours].copy() for loc in self.locals]
        self.view_stamp = [np.full(loc.degree, -np.inf) for loc in self.locals]
        self.row_of = {(int(j), loc.agent): r for loc in self.locals for r, j in enumerate(loc.neighbours.tolist())}

    def deliver(self, receiver: int, sender: int, sent: float, ts: np.ndarray, xs: np.ndarray) -> None:
        r = self.row_of[(sender, receiver)]
        if sent > self.view_stamp[receiver][r]:
            self.view_stamp[receiver][r] = sent
            self.view_t[receiver][r] = ts
            self.view_x[receiver][r] = xs

    def update(self, agent: int, eps: float) -> None:
        p, loc = self.problem, self.locals[agent]
        self.t[agent], self.x[agent] = step(loc, self.t[agent], self.x[agent], self.view_t[agent],
                                            self.view_x[agent], eps, p.mode, p.law)


def _check_run(eps: float, steps: int, tol: float) -> None:
    if not eps > 0.0 or not np.isfinite(eps):
        raise SwarmposeError(f"step size must be positive, got {eps}")
    if steps < 1:
        raise SwarmposeError(f"--steps must be at least 1, got {steps}")
    if not tol > 0.0:
        raise SwarmposeError(f"--tol must be positive, got {tol}")


def error_to_truth(problem: Problem, t: np.ndarray, x: np.ndarray,
                   measurements: PoseGraph) -> dict[str, Any] | None:
    """:func:`pose_error_to_truth` of a consensus state (axis-angle ``x``); None without truth."""
    if problem.truth_t is None or problem.truth_R is None:
        return None
    return pose_error_to_truth(problem.truth_t, problem.truth_R, t, rotation.exp(x), problem.stacked.edges,
                               measurements)



def consistency_report(problem: Problem, final: Evaluation) -> dict[str, float | int]:
    """Definitions 1–3 on the processed measurements, and Definition 2 on the offsets in use."""
    g = problem.stacked.processed_graph()
    out: dict[str, float | int] = {
        "minimal_violation_t": minimal_violation(final.delta_t) if final.delta_t is not None else 0.0,
        "minimal_violation_x": minimal_violation(final.delta_x) if final.delta_x is not None else 0.0,
    }
    out.update(pairwise_violation(g))
    out.update(global_violation(g))
    return out


def drift_report(run: Run) -> dict[str, Any] | None:
    """Predicted drift per iteration (:func:`swarmpose.consensus.equilibrium.drift`) and the measured one;
    None when consistent."""
    ev = run.final
    if ev.consistent:
        return None
    out: dict[str, Any] = {}
    measured_t, measured_x = run.measured_drift()
    for key, delta, measured in (("t", ev.delta_t, measured_t), ("x", ev.delta_x, measured_x)):
        if delta is None or is_minimally_consistent(delta):
            out[key] = None
        else:
            out[key] = drift(delta, run.eps).tolist()
        out[f"measured_{key}"] = measured.tolist()
    return out
