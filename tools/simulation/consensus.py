"""In-process simulator of the consensus estimator: synchronous and asynchronous schedules.

Both schedules run the per-agent law of :mod:`swarmpose.consensus.law` on the per-agent data of
:func:`swarmpose.consensus.law.build_local`, the reference the distributed runtime is compared with:

* ``sync``: every agent steps from the same state (one iteration = one step of all
  agents).  The default path is the vectorised :class:`~swarmpose.consensus.law.StackedMeasurements`
  law, equal to the per-agent one to rounding (tested); ``per_agent=True`` calls
  :func:`swarmpose.consensus.law.step` agent by agent.
* ``async``: an event simulation in continuous time.  Agent i updates at its own rate
  ``r_i ~ U[1 − s, 1 + s]`` updates per time unit, each interval jittered by a factor
  ``U[1 − j, 1 + j]``, so the update order is random; each update uses the latest values
  it has *received* from its neighbours, and sends its new estimate to each neighbour,
  a message being dropped with probability p or delivered after a delay ``U[0, 2·delay]``
  (late messages never overwrite newer ones).  One iteration = one time unit, about one
  update per agent.

Convergence is measured against Theorem 3 (:func:`swarmpose.consensus.problem.evaluate`) at every iteration.
"""

from __future__ import annotations

import heapq
import time
from dataclasses import dataclass, field

import numpy as np

from swarmpose.consensus.consistency import global_violation, pairwise_violation
from swarmpose.consensus.equilibrium import drift, is_minimally_consistent, minimal_violation
from swarmpose.consensus.law import step
from swarmpose.consensus.problem import Evaluation, Problem, evaluate
from swarmpose.errors import SwarmposeError
from swarmpose.geometry import rotation
from swarmpose.problem.graph import PoseGraph
from swarmpose.runtime.flags import flag
from swarmpose.tools.evaluation.truth import pose_error_to_truth

SCHEDULES = ("sync", "async")
TWO_PI = 2.0 * np.pi
CHECK_EVERY_STEP_MAX_N = 200
ASYNC = "asynchronous schedule"


@dataclass(frozen=True)
class AsyncOptions:
    """Asynchronous schedule: rate spread s, interval jitter j, drop probability, mean delay (time units)."""

    rate_spread: float = flag(0.2, "--rate-spread", "agent rates uniform in [1-S, 1+S]", metavar="S", group=ASYNC)
    jitter: float = flag(0.2, "--jitter", "each update interval × U[1-J, 1+J]", metavar="J", group=ASYNC)
    drop: float = flag(0.0, "--drop", "message drop probability", metavar="P", group=ASYNC)
    delay: float = flag(0.0, "--delay", "mean message delay, in update periods", metavar="D", group=ASYNC)
    seed: int = flag(0, "--seed", "seed of the asynchronous schedule", group=ASYNC)

    def check(self) -> None:
        if not 0.0 <= self.rate_spread < 1.0 or not 0.0 <= self.jitter < 1.0:
            raise SwarmposeError("rate spread and jitter must be in [0, 1)")
        if not 0.0 <= self.drop < 1.0:
            raise SwarmposeError("drop probability must be in [0, 1)")
        if self.delay < 0.0:
            raise SwarmposeError("delay must be non-negative")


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


class _Recorder:
    def __init__(self, problem: Problem, tol: float, mean_preserving: bool, record: bool) -> None:
        self.problem, self.tol, self.mean_preserving, self.record = problem, tol, mean_preserving, record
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
             per_agent: bool = False, record: bool = False, check_every: int | None = None) -> Run:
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
    rec = _Recorder(problem, tol, True, record)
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
              options: AsyncOptions = AsyncOptions(), record: bool = False) -> Run:
    """Asynchronous event simulation (module docstring) for up to ``steps`` time units."""
    eps = problem.default_step_size() if eps is None else eps
    _check_run(eps, steps, tol)
    options.check()
    start = time.perf_counter()
    rng = np.random.default_rng(options.seed)
    n = problem.n
    locs = sorted(problem.locals, key=lambda loc: loc.agent)
    t, x = problem.t0.copy(), problem.x0.copy()
    # What each agent has received from each neighbour: value and the sender's send time.
    view_t = [t[loc.neighbours].copy() for loc in locs]
    view_x = [x[loc.neighbours].copy() for loc in locs]
    view_stamp = [np.full(loc.degree, -np.inf) for loc in locs]
    row_of = {(int(j), loc.agent): r for loc in locs for r, j in enumerate(loc.neighbours.tolist())}
    period = 1.0 / (1.0 + options.rate_spread * rng.uniform(-1.0, 1.0, n))
    events: list[tuple[float, int, int, int, tuple]] = []
    seq = 0
    for i in range(n):
        events.append((float(rng.uniform(0.0, period[i])), seq, 0, i, ()))
        seq += 1
    heapq.heapify(events)
    rec = _Recorder(problem, tol, False, record)
    converged, diverged = rec.observe(0, t, x)
    k, updates = 0, 0

    def deliver(receiver: int, sender: int, sent: float, ts: np.ndarray, xs: np.ndarray) -> None:
        r = row_of[(sender, receiver)]
        if sent > view_stamp[receiver][r]:
            view_stamp[receiver][r] = sent
            view_t[receiver][r] = ts
            view_x[receiver][r] = xs

    while not (converged or diverged) and k < steps:
        now, _, kind, who, payload = heapq.heappop(events)
        while now > k + 1 and not (converged or diverged) and k < steps:
            k += 1
            converged, diverged = rec.observe(k, t, x)
        if converged or diverged or k >= steps:
            break
        if kind == 1:
            deliver(who, *payload)
            continue
        loc = locs[who]
        t[who], x[who] = step(loc, t[who], x[who], view_t[who], view_x[who], eps, problem.mode, problem.law)
        updates += 1
        for j in loc.neighbours.tolist():
            if options.drop > 0.0 and rng.random() < options.drop:
                continue
            if options.delay > 0.0:
                heapq.heappush(events, (now + float(rng.uniform(0.0, 2.0 * options.delay)), seq, 1, j,
                                        (who, now, t[who].copy(), x[who].copy())))
                seq += 1
            else:
                deliver(j, who, now, t[who].copy(), x[who].copy())
        gap = period[who] * (1.0 + options.jitter * float(rng.uniform(-1.0, 1.0)))
        heapq.heappush(events, (now + gap, seq, 0, who, ()))
        seq += 1
    return rec.finish("async", eps, t, x, k, updates, converged, diverged, start)


def _check_run(eps: float, steps: int, tol: float) -> None:
    if not eps > 0.0 or not np.isfinite(eps):
        raise SwarmposeError(f"step size must be positive, got {eps}")
    if steps < 1:
        raise SwarmposeError(f"--steps must be at least 1, got {steps}")
    if not tol > 0.0:
        raise SwarmposeError(f"--tol must be positive, got {tol}")


def error_to_truth(problem: Problem, t: np.ndarray, x: np.ndarray, measurements: PoseGraph) -> dict[str, object] | None:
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


def drift_report(run: Run) -> dict[str, object] | None:
    """Predicted drift per iteration (:func:`swarmpose.consensus.equilibrium.drift`) and the measured one; None when consistent."""
    ev = run.final
    if ev.consistent:
        return None
    out: dict[str, object] = {}
    measured_t, measured_x = run.measured_drift()
    for key, delta, measured in (("t", ev.delta_t, measured_t), ("x", ev.delta_x, measured_x)):
        if delta is None or is_minimally_consistent(delta):
            out[key] = None
        else:
            out[key] = drift(delta, run.eps).tolist()
        out[f"measured_{key}"] = measured.tolist()
    return out
