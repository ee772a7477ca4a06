"""``swarmpose observe``: watch a team over Zenoh and judge its convergence.

The observer works from the network alone: liveliness tokens say who is alive (joins and
leaves), ``state`` samples give the estimates, the agents' ``meas`` queryables give the
measurement graph, and ``status`` queries give iterations, rates and counters.  From the
gathered measurements it computes the estimator's reference (for consensus, the Theorem 3
equilibrium set and the minimal-consistency diagnosis) and, live, the team's relative
distance to it.  A ``--scenario`` file adds ground truth only.

Verdicts and exit codes: 0 converged (relative distance < tol with every agent alive),
2 diverging / inconsistent measurements, 3 timeout.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import zenoh

from swarmpose.runtime import wire, zconfig

EXIT_CONVERGED, EXIT_INCONSISTENT, EXIT_TIMEOUT = 0, 2, 3
STATUS_PERIOD_S = 0.5
# How often the observer of a gauss-newton team queries every agent's full estimate.
ESTIMATES_PERIOD_S = 0.5
MEAS_RETRY_S = 0.5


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


class TeamFeed:
    """Thread-safe collection of what the network says about a team in one namespace."""

    def __init__(self, session: zenoh.Session, namespace: str, dimension: int | None = None) -> None:
        self.session = session
        self.prefix = zconfig.namespace_prefix(namespace)
        self.t0 = time.monotonic()
        self._lock = threading.Lock()
        self.alive: set[int] = set()
        self.ever_alive: set[int] = set()
        self.events: list[tuple[float, str, int]] = []
        self._payloads: dict[int, tuple[bytes, float]] = {}
        self.meas: dict[int, wire.MeasurementSet | wire.PoseMeasurementSet] = {}
        self._estimates: dict[int, tuple[wire.PoseState, float]] = {}
        self.status: dict[int, dict[str, Any]] = {}
        self.dropped = 0
        self.dimension = dimension
        self._entities = [
            session.liveliness().declare_subscriber(f"{self.prefix}/alive/*", self._on_alive, history=True),
            session.declare_subscriber(f"{self.prefix}/agent/*/state", self._on_state),
        ]

    def close(self) -> None:
        for e in self._entities:
            e.undeclare()

    def _on_alive(self, sample: zenoh.Sample) -> None:
        try:
            agent = int(str(sample.key_expr).rsplit("/", 1)[1])
        except ValueError:
            return
        now = time.monotonic() - self.t0
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                if agent not in self.alive:
                    self.events.append((now, "join", agent))
                self.alive.add(agent)
                self.ever_alive.add(agent)
            else:
                if agent in self.alive:
                    self.events.append((now, "leave", agent))
                self.alive.discard(agent)

    def _on_state(self, sample: zenoh.Sample) -> None:
        parts = str(sample.key_expr).split("/")
        try:
            agent = int(parts[3])
        except (IndexError, ValueError):
            return
        with self._lock:
            self._payloads[agent] = (sample.payload.to_bytes(), time.monotonic())

    def states(self) -> dict[int, tuple[wire.State, float]]:
        """Decoded latest state of every agent with its receive time (invalid ones skipped)."""
        with self._lock:
            payloads = dict(self._payloads)
        out = {}
        for agent, (payload, at) in payloads.items():
            msg = wire.decode_state(payload, agent, self.dimension or 3)
            if isinstance(msg, wire.Rejected):
                self.dropped += 1
            else:
                out[agent] = (msg, at)
        return out

    def _query(self, what: str, timeout: float):
        """``(agent, payload)`` of every reply to ``agent/*/<what>`` (replies from odd keys skipped)."""
        for reply in self.session.get(f"{self.prefix}/agent/*/{what}", timeout=timeout):
            if reply.ok is None:
                continue
            try:
                agent = int(str(reply.ok.key_expr).split("/")[3])
            except (IndexError, ValueError):
                continue
            yield agent, reply.ok.payload.to_bytes()

    def query_measurements(self) -> None:
        """Ask every agent for its raw measurements (``agent/*/meas``)."""
        for agent, payload in self._query("meas", 2.0):
            msg = wire.decode_any_measurements(payload, agent)
            if isinstance(msg, wire.Rejected):
                self.dropped += 1
                continue
            with self._lock:
                self.meas[agent] = msg
                self.dimension = msg.dimension

    def query_estimates(self) -> None:
        """Refresh every agent's full estimate (``agent/*/estimate``; gauss-newton teams)."""
        for agent, payload in self._query("estimate", 2.0):
            msg = wire.decode_pose_state(payload, agent, self.dimension or 3)
            if isinstance(msg, wire.Rejected):
                self.dropped += 1
                continue
            with self._lock:
                self._estimates[agent] = (msg, time.monotonic())

    def estimates_by_query(self) -> dict[int, tuple[wire.PoseState, float]]:
        with self._lock:
            return dict(self._estimates)

    def query_status(self) -> None:
        """Refresh every agent's status (``agent/*/status``)."""
        for agent, payload in self._query("status", 1.0):
            msg = wire.decode_status(payload, agent)
            if not isinstance(msg, wire.Rejected):
                with self._lock:
                    self.status[agent] = msg

    def graph_complete(self) -> bool:
        """Every agent that is alive or referenced as a neighbour has served its measurements."""
        with self._lock:
            known = set(self.meas)
            wanted = set(self.alive) | {int(j) for m in self.meas.values() for j in m.to}
        return bool(known) and wanted <= known

    def alive_now(self) -> set[int]:
        with self._lock:
            return set(self.alive)

    def event_log(self) -> list[tuple[float, str, int]]:
        with self._lock:
            return list(self.events)


def message_totals(status: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """``messages`` of the report: received/dropped totals over all agents' status counters."""
    received = sum(int(s.get("counters", {}).get("received", 0)) for s in status.values())
    by_reason: dict[str, int] = {}
    for s in status.values():
        for reason, count in s.get("counters", {}).get("dropped", {}).items():
            by_reason[reason] = by_reason.get(reason, 0) + int(count)
    return {"received": received, "dropped": sum(by_reason.values()), "dropped_by_reason": by_reason}


def iteration_stats(status: dict[int, dict[str, Any]]) -> dict[str, float | None]:
    """min/median/max of the agents' iteration counters."""
    ks = [int(s["k"]) for s in status.values() if isinstance(s.get("k"), int)]
    if not ks:
        return {"min": None, "median": None, "max": None}
    return {"min": min(ks), "median": float(np.median(ks)), "max": max(ks)}


def log10_or_nan(value: float | None) -> float:
    return math.log10(value) if value and value > 0 else float("nan")


@dataclass
class ObserveOptions:
    """Options of one observation run."""

    namespace: str = "default"
    tol: float = 1e-6
    timeout_s: float = 60.0
    period_s: float = 0.1
    expected_agents: int | None = None
    settle_s: float = 1.0


class Observer:
    """Gathers a team's state from a :class:`TeamFeed` and judges it against a reference.

    ``reference_factory(measurements)`` builds the estimator's reference (for consensus,
    :class:`swarmpose.tools.evaluation.truth.ConsensusReference`) once the measurement graph is complete.
    """

    def __init__(self, feed: TeamFeed, options: ObserveOptions, reference_factory) -> None:
        self.feed = feed
        self.options = options
        self.reference_factory = reference_factory
        self.reference = None
        self.history: list[tuple[float, float]] = []  # (elapsed s, log10 distance) per evaluation
        self.distance: float | None = None
        self.residual: float | None = None
        self.estimates: dict[int, wire.State] = {}
        self.received_at: dict[int, float] = {}
        self.per_agent: dict[int, float] = {}
        self.verdict: str | None = None
        self._last_status = -math.inf
        self._last_meas = -math.inf
        self._last_estimates = -math.inf
        self._inconsistent_since: float | None = None
        self._mean_track: list[tuple[float, np.ndarray]] = []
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
        if self.reference is None or not self.feed.graph_complete() or set(self.feed.alive_now()) - set(self.feed.meas):
            if now - self._last_meas >= MEAS_RETRY_S:
                self._last_meas = now
                self.feed.query_measurements()
                enough = self.options.expected_agents is None or len(self.feed.meas) >= self.options.expected_agents
                if self.feed.graph_complete() and enough and (
                        self.reference is None or set(self.feed.meas) != set(self.reference.agents)):
                    self.reference = self.reference_factory(dict(self.feed.meas))
        if now - self._last_status >= STATUS_PERIOD_S:
            self._last_status = now
            self.feed.query_status()
        if self.reference is not None and self.reference.kind == "gauss-newton":
            if now - self._last_estimates >= ESTIMATES_PERIOD_S:
                self._last_estimates = now
                self.feed.query_estimates()
            states = self.feed.estimates_by_query()
        else:
            states = self.feed.states()
        self.estimates = {a: s for a, (s, _) in states.items()}
        self.received_at = {a: at for a, (_, at) in states.items()}
        if self.reference is None or not set(self.reference.agents) <= self.estimates.keys():
            return self._check_timeout()
        ids = self.reference.agents
        self.distance, self.per_agent, self.residual = self.reference.evaluate(self.estimates)
        self.history.append((self.elapsed(), log10_or_nan(self.distance)))
        alive = self.feed.alive_now()
        if set(ids) <= alive:
            if self.all_alive_s is None:
                self.all_alive_s = self.elapsed()
            if self.first_all_alive_s is None:
                self.first_all_alive_s = self.all_alive_s
        else:
            self.all_alive_s = None
        if not self.reference.consistent:
            self._mean_track.append((now, self.reference.mean_translation(self.estimates)))
            if self._inconsistent_since is None:
                self._inconsistent_since = now
            if now - self._inconsistent_since >= self.options.settle_s:
                return self._decide("inconsistent")
        elif self.distance < self.options.tol and set(ids) <= alive and not (self.hold and self.hold()):
            return self._decide("converged")
        return self._check_timeout()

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
        return ((m1 - m0) / max(t1 - t0, 1e-9)).tolist()

    def diagnosis(self) -> str:
        """One line for the dashboard footer and the report."""
        if self.reference is None:
            return f"gathering measurements: {len(self.feed.meas)} agents answered"
        if not self.reference.consistent:
            v = self.reference.violation
            return (f"inconsistent measurements (minimal consistency violated: ‖Σδx‖ = {v['minimal_violation_x']:.3g}, "
                    f"‖Σδt‖ = {v['minimal_violation_t']:.3g}): no equilibrium, the mean drifts")
        return f"measurements minimally consistent; Theorem 3 equilibrium known; tol {self.options.tol:g}"

    def snapshot(self) -> Snapshot:
        alive = self.feed.alive_now()
        ids = sorted(set(self.feed.ever_alive) | set(self.feed.meas) | set(self.estimates))
        now = time.monotonic()
        rows = []
        for a in ids:
            s = self.estimates.get(a)
            st = self.feed.status.get(a, {})
            rows.append(AgentRow(
                id=a, alive=a in alive, iteration=st.get("k", s.k if s else None), rate_hz=st.get("rate_hz"),
                last_seen_ms=(now - self.received_at[a]) * 1000.0 if a in self.received_at else None,
                t_norm=float(np.linalg.norm(s.t)) if s else None,
                x_norm=float(np.linalg.norm(s.x)) if s is not None and hasattr(s, "x") else None,
                distance=self.per_agent.get(a),
            ))
        events = [f"{t:7.2f}s {kind} agent {a}" for t, kind, a in self.feed.event_log()]
        total = len(self.reference.agents) if self.reference else max(len(ids), self.options.expected_agents or 0)
        return Snapshot(namespace=self.options.namespace, total=total, alive=len(alive & set(ids)) if ids else len(alive),
                        elapsed_s=self.elapsed(), distance=self.distance, history=[h for _, h in self.history[-200:]], rows=rows,
                        diagnosis=self.diagnosis(), verdict=self.verdict, events=events)

    def report(self) -> dict[str, Any]:
        """The JSON report (keys documented in README, "Observer report")."""
        ref = self.reference
        status = dict(self.feed.status)
        ids = ref.agents if ref else sorted(self.estimates)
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
            "converged_after_all_alive_s": (self.verdict_s - self.all_alive_s
                                            if self.verdict == "converged" and self.all_alive_s is not None else None),
            "iterations": iteration_stats(status),
            "messages": message_totals(status),
            "consistency": ref.violation if ref else None,
            "drift": ref.drift if ref and not ref.consistent else None,
            "drift_measured_per_s": self.measured_drift() if ref and not ref.consistent else None,
            "estimates": ref.estimates_report(self.estimates) if ref else [],
            "estimator": ref.kind if ref else None,
            "equilibrium": None,
            "error_to_truth": None,
            "events": [{"t": t, "event": kind, "agent": a} for t, kind, a in self.feed.event_log()],
            "history": [{"t": t, "log10_distance": h} for t, h in self.history[::10]],
            "faults": {str(a): {**s.get("counters", {}), "stale": s.get("stale"), "resumed_from": s.get("resumed_from"),
                                "inc": s.get("inc")} for a, s in sorted(status.items())},
        }
        if ref is not None and set(ids) <= self.estimates.keys():
            out["equilibrium"] = ref.reference_report(self.estimates)
            out["error_to_truth"] = ref.error_to_truth(self.estimates)
            out.update(ref.extra_report(self.estimates))
        return out
