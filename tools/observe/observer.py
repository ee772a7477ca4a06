"""The observer: watches a team over Zenoh (:class:`~.feed.TeamFeed`) and judges it.

It works from the network alone.  Once the gathered ``meas`` replies form a complete graph it
builds the judge of the team's estimator family (:func:`swarmpose.families.make_judge`: for
consensus the Theorem 3 equilibrium set and the minimal-consistency diagnosis, for gauss-newton
the centralized optimum) and, live, measures the team against it.  A scenario adds ground truth
only.

Verdicts: ``converged`` (distance < tol with every agent alive), ``inconsistent`` (minimal
consistency violated: no equilibrium, the mean drifts), ``timeout``.
"""

from __future__ import annotations

import collections
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from swarmpose.families import Judge
from swarmpose.runtime import zconfig
from swarmpose.runtime.security import Security
from swarmpose.tools.evaluation.truth import team_error_to_truth
from swarmpose.tools.formats.poses import finite_pose_entries
from swarmpose.tools.observe.feed import TeamFeed
from swarmpose.tools.observe.history import ThinnedHistory

STATUS_PERIOD_S = 0.5
# The dashboard's Hz: iterations over the last RATE_WINDOW_S of status replies (at least two of them).
RATE_WINDOW_S = 2.0
# The report's convergence history: every evaluation (one a poll) up to this many, evenly thinned beyond.
REPORT_HISTORY_POINTS = 600
# The dashboard's sparkline: the last this many evaluations.
SPARKLINE_POINTS = 200
T = TypeVar("T")
# How often an observer that reads estimates by query (gauss-newton teams) asks every agent.
ESTIMATES_PERIOD_S = 0.5
MEAS_RETRY_S = 0.5


@dataclass(frozen=True)
class ObserveOptions:
    """Where to watch a team and how to judge it.

    ``connect``/``config_file``/``security``/``lease_ms`` make the observer's Zenoh session
    (:func:`swarmpose.tools.observe.watch.observe`); the rest is the judgement: converged when
    the distance is below ``tol`` with every agent alive, ``timeout_s`` at most, polling every
    ``period_s``, waiting for ``expected_agents`` before judging, and an inconsistent verdict
    only after ``settle_s`` of inconsistency.  ``scenario_path`` adds ground truth.
    """

    namespace: str = "default"
    connect: tuple[str, ...] = ()
    config_file: str | None = None
    security: Security | None = None
    lease_ms: int = zconfig.DEFAULT_LEASE_MS
    tol: float = 1e-6
    timeout_s: float = 60.0
    period_s: float = 0.1
    expected_agents: int | None = None
    settle_s: float = 1.0
    scenario_path: str | None = None


@dataclass
class AgentRow:
    """One dashboard/report row."""

    id: int
    alive: bool
    iteration: int | None
    rate_hz: float | None
    last_seen_ms: float | None
    t_norm: float | None
    x_norm: float | None
    distance: float | None


@dataclass
class Snapshot:
    """Everything the dashboard and the JSON report show at one instant."""

    namespace: str
    total: int
    alive: int
    elapsed_s: float
    distance: float | None
    history: list[float]
    rows: list[AgentRow]
    diagnosis: str
    verdict: str | None = None
    events: list[str] = field(default_factory=list)


def message_totals(status: Mapping[int, dict[str, Any]]) -> dict[str, Any]:
    """``messages`` of the report: received/dropped totals over all agents' status counters."""
    received = sum(int(s.get("counters", {}).get("received", 0)) for s in status.values())
    by_reason: dict[str, int] = {}
    for s in status.values():
        for reason, count in s.get("counters", {}).get("dropped", {}).items():
            by_reason[reason] = by_reason.get(reason, 0) + int(count)
    return {"received": received, "dropped": sum(by_reason.values()), "dropped_by_reason": by_reason}


def iteration_stats(status: Mapping[int, dict[str, Any]]) -> dict[str, float | None]:
    """min/median/max of the agents' iteration counters."""
    ks = [int(s["k"]) for s in status.values() if isinstance(s.get("k"), int)]
    if not ks:
        return {"min": None, "median": None, "max": None}
    return {"min": min(ks), "median": float(np.median(ks)), "max": max(ks)}


def evenly_sampled(points: Sequence[T], limit: int) -> list[T]:
    """At most ``limit`` of ``points``, evenly spaced, the first and the last always among them."""
    if len(points) <= limit:
        return list(points)
    return [points[k] for k in np.unique(np.linspace(0, len(points) - 1, limit).round().astype(int))]


def log10_or_nan(value: float | None) -> float:
    return math.log10(value) if value and value > 0 else float("nan")


def _pose_report(judge: Judge, estimates: Mapping[int, Any]) -> list[dict[str, Any]]:
    """The report's ``poses``; empty for a diverged team whose estimates (finite, so the wire admitted
    them, but up to ~1e308) give no rotations — the report must still be written."""
    with np.errstate(all="ignore"):
        try:
            t, R = judge.poses(estimates)
        except np.linalg.LinAlgError:
            return []
    return finite_pose_entries(judge.pose_ids, judge.owner, t, R)


class Observer:
    """Gathers a team's state from a :class:`TeamFeed` and judges it against its family's judge.

    ``make_judge(measurements)`` builds the judge once the measurement graph is complete (again
    when the set of agents changes).
    """

    def __init__(self, feed: TeamFeed, options: ObserveOptions, make_judge: Callable[[dict[int, Any]], Judge]) -> None:
        self.feed = feed
        self.options = options
        self.make_judge = make_judge
        self.judge: Judge | None = None
        self.history = ThinnedHistory(2 * REPORT_HISTORY_POINTS, SPARKLINE_POINTS)
        self.distance: float | None = None
        self.residual: float | None = None
        self.estimates: dict[int, Any] = {}
        self.received_at: dict[int, float] = {}
        self.per_agent: dict[int, float] = {}
        self.verdict: str | None = None
        self._last_status = -math.inf
        self._last_meas = -math.inf
        self._last_estimates = -math.inf
        self._inconsistent_since: float | None = None
        # (time, mean translation) at the first and the latest inconsistent evaluation
        self._mean_track: list[tuple[float, np.ndarray]] = []
        self._iterations: dict[int, collections.deque[tuple[float, int, int]]] = {}  # (time, inc, k) per status
        self.all_alive_s: float | None = None
        self.first_all_alive_s: float | None = None
        self.verdict_s: float | None = None
        # While this returns True a convergence verdict is held back (a fault schedule is running).
        self.hold: Callable[[], bool] | None = None

    def elapsed(self) -> float:
        return time.monotonic() - self.feed.t0

    def poll(self) -> str | None:
        """One observation step; returns a verdict once there is one."""
        now = time.monotonic()
        self._refresh_measurements(now)
        if now - self._last_status >= STATUS_PERIOD_S:
            self._last_status = now
            self.feed.query_status()
            self.record_iterations(now)
        self._read_estimates(now)
        judge = self.judge
        if judge is None or not set(judge.agents) <= self.estimates.keys():
            return self._check_timeout()
        self.distance, self.per_agent, self.residual = judge.evaluate(self.estimates)
        self.history.append(self.elapsed(), log10_or_nan(self.distance))
        alive = self.feed.alive_now()
        self._track_all_alive(set(judge.agents) <= alive)
        if not judge.consistent:
            self._mean_track[1:] = [(now, judge.mean_translation(self.estimates))]
            if self._inconsistent_since is None:
                self._inconsistent_since = now
            if now - self._inconsistent_since >= self.options.settle_s:
                return self._decide("inconsistent")
        elif self.distance < self.options.tol and set(judge.agents) <= alive and not (self.hold and self.hold()):
            return self._decide("converged")
        return self._check_timeout()

    def _refresh_measurements(self, now: float) -> None:
        """Ask for ``meas`` while the graph is incomplete or an agent is alive that did not answer;
        (re)build the judge once the graph is complete and the agents changed."""
        feed = self.feed
        if self.judge is not None and feed.graph_complete() and not set(feed.alive_now()) - set(feed.meas):
            return
        if now - self._last_meas < MEAS_RETRY_S:
            return
        self._last_meas = now
        feed.query_measurements()
        enough = self.options.expected_agents is None or len(feed.meas) >= self.options.expected_agents
        if feed.graph_complete() and enough and (self.judge is None or set(feed.meas) != set(self.judge.agents)):
            self.judge = self.make_judge(dict(feed.meas))

    def _read_estimates(self, now: float) -> None:
        """The team's latest estimates, where its judge reads them (published states or queries)."""
        judge = self.judge
        if judge is None:
            states: dict[int, tuple[Any, float]] = {}
        elif judge.estimate_key == "estimate":
            if now - self._last_estimates >= ESTIMATES_PERIOD_S:
                self._last_estimates = now
                self.feed.query_estimates(judge.decode_estimate)
            states = self.feed.estimates_by_query()
        else:
            states = self.feed.states(judge.decode_estimate)
        self.estimates = {a: s for a, (s, _) in states.items()}
        self.received_at = {a: at for a, (_, at) in states.items()}

    def _track_all_alive(self, all_alive: bool) -> None:
        if not all_alive:
            self.all_alive_s = None
            return
        if self.all_alive_s is None:
            self.all_alive_s = self.elapsed()
        if self.first_all_alive_s is None:
            self.first_all_alive_s = self.all_alive_s

    def _decide(self, verdict: str) -> str:
        self.verdict = verdict
        self.verdict_s = self.elapsed()
        self.feed.query_status()
        return verdict

    def _check_timeout(self) -> str | None:
        if self.elapsed() >= self.options.timeout_s:
            return self._decide("timeout")
        return None

    def measured_drift(self) -> list[float] | None:
        """Velocity of the team's mean translation (m/s) over the observation, if inconsistent."""
        if len(self._mean_track) < 2:
            return None
        (t0, m0), (t1, m1) = self._mean_track[0], self._mean_track[-1]
        drift: list[float] = ((m1 - m0) / max(t1 - t0, 1e-9)).tolist()
        return drift

    def diagnosis(self) -> str:
        """One line for the dashboard footer and the report."""
        if self.judge is None:
            return f"gathering measurements: {len(self.feed.meas)} agents answered"
        return self.judge.diagnosis(self.options.tol)

    def record_iterations(self, now: float) -> None:
        """Remember each agent's iteration counter at this status reply (the last RATE_WINDOW_S)."""
        for agent, st in self.feed.status.items():
            k, inc = st.get("k"), st.get("inc")
            if not isinstance(k, int) or not isinstance(inc, int):
                continue
            track = self._iterations.setdefault(agent, collections.deque())
            if track and track[-1][1] != inc:  # a restarted agent counts afresh
                track.clear()
            track.append((now, inc, k))
            while len(track) > 2 and now - track[0][0] > RATE_WINDOW_S:
                track.popleft()

    def iteration_rate(self, agent: int) -> float | None:
        """Iterations per second of ``agent`` as the observer saw its counter grow (None before two
        status replies); the agent's own figure counts only whole seconds, so a team that converges
        in under one showed 0."""
        track = self._iterations.get(agent)
        if not track or len(track) < 2 or track[-1][0] <= track[0][0]:
            return None
        (t0, _, k0), (t1, _, k1) = track[0], track[-1]
        return (k1 - k0) / (t1 - t0)

    def _row(self, agent: int, alive: set[int], now: float) -> AgentRow:
        s = self.estimates.get(agent)
        st = self.feed.status.get(agent, {})
        t_norm, x_norm = self.judge.norms(s) if s is not None and self.judge is not None else (None, None)
        return AgentRow(
            id=agent, alive=agent in alive, iteration=st.get("k", s.k if s is not None else None),
            rate_hz=self.iteration_rate(agent),
            last_seen_ms=(now - self.received_at[agent]) * 1000.0 if agent in self.received_at else None,
            t_norm=t_norm, x_norm=x_norm, distance=self.per_agent.get(agent))

    def snapshot(self) -> Snapshot:
        alive = self.feed.alive_now()
        ids = sorted(set(self.feed.ever_alive) | set(self.feed.meas) | set(self.estimates))
        now = time.monotonic()
        rows = [self._row(a, alive, now) for a in ids]
        events = [f"{t:7.2f}s {kind} agent {a}" for t, kind, a in self.feed.event_log()]
        total = len(self.judge.agents) if self.judge else max(len(ids), self.options.expected_agents or 0)
        return Snapshot(namespace=self.options.namespace, total=total,
                        alive=len(alive & set(ids)) if ids else len(alive), elapsed_s=self.elapsed(),
                        distance=self.distance, history=[h for _, h in self.history.recent()],
                        rows=rows, diagnosis=self.diagnosis(), verdict=self.verdict, events=events)

    def report(self) -> dict[str, Any]:
        """The JSON report (keys documented in README, "Observer report")."""
        judge = self.judge
        status = dict(self.feed.status)
        ids = judge.agents if judge else sorted(self.estimates)
        out: dict[str, Any] = {
            "converged": self.verdict == "converged",
            "verdict": self.verdict,
            "agents": len(ids),
            "alive": len(self.feed.alive_now()),
            "distance_to_equilibrium": self.distance,
            "residual": self.residual,
            "tol": self.options.tol,
            "wall_s": self.elapsed(),
            "all_alive_s": self.all_alive_s,
            "first_all_alive_s": self.first_all_alive_s,
            "verdict_s": self.verdict_s,
            # (a verdict always comes with its verdict_s: _decide sets both)
            "converged_after_all_alive_s": (
                self.verdict_s - self.all_alive_s
                if self.verdict == "converged" and self.verdict_s is not None and self.all_alive_s is not None
                else None
            ),
            "iterations": iteration_stats(status),
            "messages": message_totals(status),
            "consistency": judge.violation if judge else None,
            "drift": judge.drift if judge and not judge.consistent else None,
            "drift_measured_per_s": self.measured_drift() if judge and not judge.consistent else None,
            "poses": [],
            "estimates": judge.estimates_report(self.estimates) if judge else [],
            "estimator": judge.kind if judge else None,
            "equilibrium": None,
            "error_to_truth": None,
            "events": [{"t": t, "event": kind, "agent": a} for t, kind, a in self.feed.event_log()],
            "history": [{"t": t, "log10_distance": h}
                        for t, h in evenly_sampled(self.history.points(), REPORT_HISTORY_POINTS)],
            "faults": {str(a): {**s.get("counters", {}), "stale": s.get("stale"), "resumed_from": s.get("resumed_from"),
                                "resume": s.get("resume"), "inc": s.get("inc")} for a, s in sorted(status.items())},
        }
        if judge is not None and set(ids) <= self.estimates.keys():
            out["poses"] = _pose_report(judge, self.estimates)
            out["equilibrium"] = judge.reference_report(self.estimates)
            out["error_to_truth"] = team_error_to_truth(judge, self.estimates)
            out.update(judge.extra_report(self.estimates))
        return out
