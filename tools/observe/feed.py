"""What the network says about a team in one namespace, collected on Zenoh's threads.

Liveliness tokens say who is alive (joins and leaves), ``state`` samples carry the agents'
published estimates, and queries of ``meas``, ``estimate`` and ``status`` give the measurement
graph, full estimates and counters.  Payloads are kept raw and decoded by whoever knows the
team's estimator family (the observer's judge); ``meas`` replies are decoded by every
registered family (:func:`swarmpose.families.decode_measurements`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import zenoh

from swarmpose import families
from swarmpose.runtime import wire, zconfig

# A validating decoder: (payload, agent id from the key) → the message, or a Rejected.
Decoder = Callable[[bytes, int], Any]


class TeamFeed:
    """Thread-safe collection of what the network says about a team in one namespace."""

    def __init__(self, session: zenoh.Session, namespace: str) -> None:
        self.session = session
        self.prefix = zconfig.namespace_prefix(namespace)
        self.t0 = time.monotonic()
        self._lock = threading.Lock()
        self.alive: set[int] = set()
        self.ever_alive: set[int] = set()
        self.events: list[tuple[float, str, int]] = []
        self._payloads: dict[int, tuple[bytes, float]] = {}
        self.meas: dict[int, Any] = {}
        self._estimates: dict[int, tuple[Any, float]] = {}
        self.status: dict[int, dict[str, Any]] = {}
        self.dropped = 0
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
                    # What it published before it left (a previous incarnation's, or a frozen agent's) is
                    # not what it holds now: a restarted agent publishes only once its start-up round has
                    # settled what it resumes from, so a verdict waits for that (docs/runtime.md).
                    self._payloads.pop(agent, None)
                    self._estimates.pop(agent, None)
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

    def states(self, decode: Decoder) -> dict[int, tuple[Any, float]]:
        """The latest published state of every agent, decoded by ``decode``, with its receive time
        (invalid ones skipped and counted)."""
        with self._lock:
            payloads = dict(self._payloads)
        out = {}
        for agent, (payload, at) in payloads.items():
            msg = decode(payload, agent)
            if isinstance(msg, wire.Rejected):
                self.dropped += 1
            else:
                out[agent] = (msg, at)
        return out

    def _query(self, what: str, timeout: float) -> Iterator[tuple[int, bytes]]:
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
            msg = families.decode_measurements(payload, agent)
            if isinstance(msg, wire.Rejected):
                self.dropped += 1
                continue
            with self._lock:
                self.meas[agent] = msg

    def query_estimates(self, decode: Decoder) -> None:
        """Refresh every agent's full estimate (``agent/*/estimate``), decoded by ``decode``."""
        for agent, payload in self._query("estimate", 2.0):
            msg = decode(payload, agent)
            if isinstance(msg, wire.Rejected):
                self.dropped += 1
                continue
            with self._lock:
                self._estimates[agent] = (msg, time.monotonic())

    def estimates_by_query(self) -> dict[int, tuple[Any, float]]:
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
