"""``swarmpose agent``: one OS process per agent, a Zenoh client of a router.

Lifecycle: open one session; declare the liveliness token ``swarmpose/<ns>/alive/<id>``,
the ``meas`` and ``status`` queryables, one subscriber per neighbour's ``state``, and one
queryable per neighbour's ``state`` key that serves the last state this agent accepted
from that neighbour (or answers that it holds none); run the start-up round — query every
neighbour's ``meas`` until all have answered and, at the same time, its own ``state`` key
until the neighbours have said whether they hold its last state, taking it up if one does
(a restart; :mod:`swarmpose.runtime.resume`); then loop at the agent's own rate, each step
using the latest state received from each neighbour — no barrier, no global clock — and
publish the estimate.
SIGINT/SIGTERM (or the parent's exit with ``--watch-parent``) undeclare everything and
close the session.

Why a restarted agent resumes from what its neighbours hold: they are exactly the values
the rest of the team is using for it, so resuming injects no disturbance (restarting from
the scenario's initial estimate would, and in ``translation`` mode would move the mean and
so the Theorem 3 point); the neighbours are the only processes sure to have them (an
observer is optional), and the query rides on the agent's own ``state`` key, so the key
space does not grow.  The newest valid copy (by stamp) wins.
"""

from __future__ import annotations

import functools
import gc
import os
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import zenoh

from swarmpose.errors import SwarmposeError
from swarmpose.runtime import gil, state_file, wire, zconfig
from swarmpose.runtime.estimator import Estimator
from swarmpose.runtime.faults import Pause, ReceiveFaults
from swarmpose.runtime.heap import HeapTrimmer
from swarmpose.runtime.neighbours import NeighbourTable, is_newer
from swarmpose.runtime.pacing import CONTROL_S, RateController
from swarmpose.runtime.resume import Resumption, holder_tag
from swarmpose.runtime.security import Security
from swarmpose.runtime.telemetry import Telemetry

HANDSHAKE_RETRY_S = 0.25
# An agent with no news republishes its state at least this often (late joiners, observers), and
# sooner when its own steps are faster (:func:`republish_after`).
HEARTBEAT_S = 0.2
# A lock-step estimator's messages are delivered reliably (the publisher blocks, it never drops),
# so its heartbeat only covers neighbours that subscribed late; its messages can be megabytes.
LOCKSTEP_HEARTBEAT_S = 1.0
# With --rate 0, an agent with no news sleeps until a state arrives, but looks again after
# NEWS_WAIT_S (stop requests, heartbeat) — or IDLE_WAIT_S while injected delays hold states back.
IDLE_WAIT_S = 0.0005
NEWS_WAIT_S = 0.05
STARTUP_QUERY_TIMEOUT_S = 1.0
INTERVAL_SMOOTHING = 0.9
# An agent without news republishes after this many of its own step intervals (republish_after).
REPUBLISH_INTERVALS = 2.0


def staleness(latest: dict[int, Any], interval_s: float, now: float) -> float:
    """How old the oldest neighbour value is, in this agent's own step intervals: what the
    estimator's delay damping needs (:func:`swarmpose.runtime.estimator.stale_step_scale`).

    Ages are measured with the senders' stamps: they assume clocks synchronised to well below the
    delay (NTP); a clock ahead of ours only weakens the damping back to the plain law.  ``now`` is
    this agent's wall-clock time (``time.time()``) when the step is taken, ``interval_s`` its
    smoothed step interval.
    """
    age = now - min(s.stamp for s in latest.values())
    return max(age, 0.0) / interval_s


def republish_after(interval_s: float, settled: bool = False) -> float:
    """Seconds without a publication after which an agent republishes its latest state (fresh stamp):
    ``REPUBLISH_INTERVALS`` of its own smoothed step intervals, at most :data:`HEARTBEAT_S`; the
    heartbeat itself once ``settled`` (its last step changed nothing).

    An agent steps only when a neighbour sent something new, and publishes only when it steps, so a
    lost message is news that never comes: with every message lost with probability ½ (``--loss``)
    each step reaches about one neighbour, so the chain of steps dies out and the team waits for the
    next heartbeat (docs/runtime.md has the rates).  Republishing after two step intervals of silence
    replaces a lost state while it is as old as a delivered one gets under queueing (``--rate auto``
    holds a value's age at about two steps, :mod:`swarmpose.runtime.pacing`).
    In a team whose news comes every step nothing changes: an agent's intervals are the gaps between
    its neighbours' news, so it republishes only after two of them.

    A settled agent's state is what it last sent, and a lost copy of it loses nothing its neighbours
    do not hold already or get at the next heartbeat: a converged team then sends heartbeats only,
    and leaves the processors to the rest of the machine (an observer starting, other jobs), where
    republishing every two intervals would keep every neighbour stepping at the team's full rate.
    """
    if settled:
        return HEARTBEAT_S
    return min(HEARTBEAT_S, REPUBLISH_INTERVALS * interval_s)


@dataclass
class RuntimeOptions:
    """Run-time options of an agent process: where it connects, how fast it runs, its faults."""

    namespace: str = "default"
    connect: list[str] = field(default_factory=list)
    config_file: str | None = None
    rate_hz: float = 100.0
    adaptive_rate: bool = False  # --rate auto: rate_hz is the cap of :class:`~.pacing.RateController`
    lease_ms: int = zconfig.DEFAULT_LEASE_MS
    handshake_timeout_s: float = 30.0
    connect_timeout_s: float = zconfig.DEFAULT_CONNECT_TIMEOUT_MS / 1000.0
    security: Security | None = None
    stale_after_s: float = 1.0
    faults: ReceiveFaults = field(default_factory=ReceiveFaults)
    pause: Pause | None = None
    telemetry_dir: str | None = None
    resume: bool = True
    state_dir: str | None = None


class Agent:
    """One agent: transport, handshake and the asynchronous update loop around an estimator."""

    def __init__(self, estimator: Estimator, options: RuntimeOptions) -> None:
        self.estimator = estimator
        self.options = options
        self.prefix = zconfig.namespace_prefix(options.namespace)
        self.me = estimator.agent
        self.neighbours = list(estimator.neighbours)
        self.incarnation = secrets.randbits(31)
        self.table = NeighbourTable(self.neighbours, estimator.decode_state, estimator.on_accept)
        self.iteration = 0
        self.phase = "handshake"
        self.resumed_from: int | None = None
        self.resumption = Resumption(self.me, self.neighbours, estimator.decode_state, options.resume)
        self.stopping = threading.Event()  # set by stop(), a signal or the parent's exit
        self._news = threading.Event()  # set when a neighbour's state is accepted
        self._rate = 0.0
        self._meas_payload = estimator.meas_payload()
        self.store, self.saved = self._state_file(options)

    def _state_file(self, options: RuntimeOptions) -> tuple[state_file.StateStore | None, state_file.Saved | None]:
        """``--state-dir``: the store that keeps this agent's file current, and what the file held
        (read only when resuming; a file that is not this agent's raises, naming it and why)."""
        if options.state_dir is None:
            return None, None
        digest = state_file.fingerprint(type(self.estimator).__name__, self._meas_payload)
        path = state_file.state_path(options.state_dir, self.me)
        saved = state_file.load_state(path, self.me, digest, self.estimator.decode_state) if options.resume else None
        if saved is not None:
            self.table.restore_counters(saved.counters)
            injected = saved.counters.get("injected_loss")
            if isinstance(injected, int) and injected >= 0:
                options.faults.injected_drops += injected
        return state_file.StateStore(path, self.me, digest), saved

    def stop(self) -> None:
        """Ask :meth:`run` to return (safe from any thread, or a signal handler)."""
        self.stopping.set()

    # -- Zenoh callbacks ----------------------------------------------------------------
    def _on_state(self, j: int, sample: zenoh.Sample) -> None:
        gil.keep_thread_state()  # runs on a Zenoh thread: keep its Python thread state between messages
        payload = sample.payload.to_bytes()
        if self.options.faults.admit(j, payload) and self.table.offer(j, payload):
            self._news.set()

    def _on_meas_query(self, query: zenoh.Query) -> None:
        query.reply(f"{self.prefix}/agent/{self.me}/meas", self._meas_payload)

    def _on_status_query(self, query: zenoh.Query) -> None:
        query.reply(f"{self.prefix}/agent/{self.me}/status", wire.encode_status(self.status()))

    def _on_estimate_query(self, query: zenoh.Query) -> None:
        payload = self.estimator.estimate_payload()
        if payload is not None:
            query.reply(f"{self.prefix}/agent/{self.me}/estimate", payload)

    def _on_held_state_query(self, j: int, query: zenoh.Query) -> None:
        """Serve ``j`` the last state accepted from it, or say explicitly that there is none."""
        payload = self.table.held_payload(j)
        if payload is not None:
            query.reply(f"{self.prefix}/agent/{j}/state", payload, attachment=holder_tag(self.me))
        else:
            query.reply_err(holder_tag(self.me))

    def status(self) -> dict[str, Any]:
        """What ``status`` serves: iteration, rate, neighbours heard and stale, counters."""
        counters = self.table.counters()
        counters["injected_loss"] = self.options.faults.injected_drops
        return {
            "id": self.me,
            "inc": self.incarnation,
            "phase": self.phase,
            "k": self.iteration,
            "rate_hz": self._rate,
            "neighbours": self.neighbours,
            "heard": self.table.heard_within(self.options.stale_after_s),
            "stale": self.table.stale(self.options.stale_after_s),
            "residual": float(self.estimator.residual()) if self.phase == "running" else None,
            "resumed_from": self.resumed_from,
            "resume": self.resumption.report(),
            "counters": counters,
            "pid": os.getpid(),
        }

    # -- start-up -------------------------------------------------------------------------
    def handshake(self, session: zenoh.Session, publish: Callable[[], None]) -> bool:
        """The start-up round: ask every silent neighbour for its raw measurements, and (until
        :attr:`resumption` is settled) every neighbour for this agent's held state, round after
        round until all have answered, in any start order; False if stopped meanwhile.

        Nothing is published before the resumption is settled: a neighbour would accept the
        new incarnation's state and hold it in place of the one this agent is asking for.
        """
        pending = set(self.neighbours) if self.estimator.handshake else set()
        answers: dict[int, Any] = {}
        deadline = time.monotonic() + self.options.handshake_timeout_s
        while (pending or not self.resumption.settled) and not self.stopping.is_set():
            own = (None if self.resumption.settled else
                   session.get(f"{self.prefix}/agent/{self.me}/state", timeout=STARTUP_QUERY_TIMEOUT_S,
                               consolidation=zenoh.ConsolidationMode.NONE))
            # Ask every silent neighbour at once; each reply handler is drained afterwards.
            queries = {j: session.get(f"{self.prefix}/agent/{j}/meas", timeout=STARTUP_QUERY_TIMEOUT_S)
                       for j in sorted(pending)}
            if own is not None:
                self.resumption.take(own, self.table.count_drop)
                self._resume_if_settled()
            pending -= self._measurements(queries, answers)
            if self.resumption.settled:
                publish()
            if time.monotonic() > deadline:
                self.resumption.time_out()
                self._resume_if_settled()
                if pending:
                    raise SwarmposeError(
                        f"agent {self.me}: neighbours {sorted(pending)} did not answer the start-up round "
                        f"within {self.options.handshake_timeout_s:g} s")
            elif pending or not self.resumption.settled:
                self.stopping.wait(HANDSHAKE_RETRY_S)
        if pending or not self.resumption.settled:
            return False
        self.estimator.start(answers)
        return True

    def _measurements(self, queries: dict[int, Any], answers: dict[int, Any]) -> set[int]:
        """Drain the ``meas`` queries into ``answers``; the neighbours that answered validly."""
        for j, replies in queries.items():
            for reply in replies:
                if reply.ok is None:
                    continue
                msg = self.estimator.decode_measurements(reply.ok.payload.to_bytes(), j)
                if isinstance(msg, wire.Rejected):
                    self.table.count_drop(f"meas_{msg.reason}")
                else:
                    answers[j] = msg
        return set(answers)

    def _resume_if_settled(self) -> None:
        """Once the resumption is settled, take up the newest of the state file's state and the
        copies the neighbours hold (the replay rule; the file wins a tie), if any (once)."""
        r = self.resumption
        if not r.settled or r.source is not None:
            return
        held, saved = r.best, self.saved
        if saved is not None and (held is None or is_newer(saved.state, held)):
            r.source, restore, k = "state file", saved.restore, saved.state.k
        elif held is not None:
            r.source, restore, k = "neighbours", held, held.k
        else:
            r.source = "none"
            return
        self.estimator.resume(restore)
        self.iteration = self.resumed_from = k

    def _persist(self) -> None:
        """``--state-dir``: this iteration's state and counters to the file (before it is published)."""
        if self.store is None:
            return
        counters = self.table.counters()
        counters["injected_loss"] = self.options.faults.injected_drops
        self.store.save(self.incarnation, self.iteration, time.time(),
                        self.estimator.state_payload(self.incarnation, self.iteration, time.time()),
                        self.estimator.estimate_payload(), counters)

    # -- main loop ------------------------------------------------------------------------
    def run(self) -> int:
        """Open the session and run until stopped; returns the exit code."""
        conf = zconfig.client_config(self.options.connect, self.options.config_file, self.options.lease_ms,
                                     connect_timeout_ms=round(self.options.connect_timeout_s * 1000),
                                     security=self.options.security)
        telemetry = (Telemetry(self.options.telemetry_dir, self.me, self.incarnation)
                     if self.options.telemetry_dir else None)
        with zconfig.open_session(conf, f"agent {self.me}") as session:
            token = session.liveliness().declare_token(f"{self.prefix}/alive/{self.me}")
            own = f"{self.prefix}/agent/{self.me}"
            queryables = [session.declare_queryable(f"{own}/meas", self._on_meas_query),
                          session.declare_queryable(f"{own}/status", self._on_status_query),
                          session.declare_queryable(f"{own}/estimate", self._on_estimate_query)]
            queryables += [session.declare_queryable(f"{self.prefix}/agent/{j}/state",
                                                     functools.partial(self._on_held_state_query, j))
                           for j in self.neighbours]
            # Run on Zenoh's receive thread (indirect=False): the default hands every sample to a
            # Python thread of its own per subscriber, a wake-up and a GIL hand-over per message
            # that cost more than decoding it (docs/consensus.md, "Hot path").
            subscribers = [session.declare_subscriber(
                f"{self.prefix}/agent/{j}/state", zenoh.handlers.Callback(functools.partial(self._on_state, j),
                                                                          indirect=False))
                for j in self.neighbours]
            # A lock-step estimator cannot skip a message: block rather than drop when the link is busy,
            # and send each state at once (express), as every stage waits for it. The others let Zenoh
            # batch (at most its 1 ms time limit): the router then writes several neighbours' states to an
            # agent at once, fewer wake-ups per delivered message (docs/consensus.md, "Hot path").
            lockstep = self.estimator.lockstep
            congestion = zenoh.CongestionControl.BLOCK if lockstep else zenoh.CongestionControl.DROP
            publisher = session.declare_publisher(f"{self.prefix}/agent/{self.me}/state", express=lockstep,
                                                  congestion_control=congestion)

            def publish() -> None:
                publisher.put(self.estimator.state_payload(self.incarnation, self.iteration, time.time()))

            try:
                if self.handshake(session, publish) and not self.stopping.is_set():
                    self.phase = "running"
                    self._loop(publish, telemetry)
            finally:
                token.undeclare()
                publisher.undeclare()
                for queryable in queryables:
                    queryable.undeclare()
                for subscriber in subscribers:
                    subscriber.undeclare()
                if telemetry is not None:
                    telemetry.close()
                if self.store is not None:
                    self.store.close()
        return 0

    def _loop(self, publish: Callable[[], None], telemetry: Telemetry | None) -> None:
        """Update at most at the agent's rate, and only when a neighbour has sent something new.

        Re-applying the same neighbour values would only replay the last step's information
        (and burn CPU that a 2-core team needs for delivering messages), so a tick without
        news is skipped; the state is then republished after :func:`republish_after` (a lock-step
        estimator's at ``LOCKSTEP_HEARTBEAT_S``), for lost messages and late joiners.
        """
        opts = self.options
        # What start-up built (modules, the estimator's constants) lives as long as the process: out of
        # the collector's generations, so its full collections do not walk it again and again.
        gc.freeze()
        heap = HeapTrimmer()
        lockstep = self.estimator.lockstep
        clock = _LoopClock(time.monotonic(), 1.0 / opts.rate_hz if opts.rate_hz > 0 else IDLE_WAIT_S)
        controller = RateController(opts.rate_hz) if opts.adaptive_rate and opts.rate_hz > 0 else None
        period = 1.0 / opts.rate_hz if opts.rate_hz > 0 else 0.0
        while not self.stopping.is_set():
            for j, payload in opts.faults.due():
                self.table.offer(j, payload)
            if self._pause_if_due(clock):
                break
            stepped = self._step_if_news(clock, publish, telemetry)
            now = time.monotonic()
            republish = LOCKSTEP_HEARTBEAT_S if lockstep else republish_after(clock.interval, clock.settled)
            if now - clock.last_publish >= republish:
                publish()
                clock.last_publish = now
            heap.maybe_trim(now)
            if now - clock.window_start >= 1.0:
                self._rate = clock.window_count / (now - clock.window_start)
                clock.window_start, clock.window_count = now, 0
            if controller is not None and now - clock.last_control >= CONTROL_S:
                period = 1.0 / controller.update(self.table.queue_delays())
                clock.last_control = now
            clock.next_tick += period
            delay = clock.next_tick - now
            if delay > 0:
                self.stopping.wait(delay)
                continue
            clock.next_tick = now
            if not stepped:
                # nothing new: sleep until a neighbour's state arrives (held-back faulty deliveries
                # are released by this loop, so then look again soon)
                self._news.wait(IDLE_WAIT_S if opts.faults.delaying else NEWS_WAIT_S)

    def _pause_if_due(self, clock: _LoopClock) -> bool:
        """``--pause-after``: freeze once at its iteration (no update, no publish); True if stopped meanwhile."""
        pause = self.options.pause
        if pause is None or clock.paused or self.iteration < pause.after:
            return False
        clock.paused = True
        self.phase = "paused"
        if self.stopping.wait(pause.seconds):
            return True
        self.phase = "running"
        clock.next_tick = time.monotonic()
        return False

    def _step_if_news(self, clock: _LoopClock, publish: Callable[[], None], telemetry: Telemetry | None) -> bool:
        """One estimator step if a neighbour sent something new since the last one (and every
        neighbour has been heard); publishes what it produced.  Whether it stepped."""
        self._news.clear()
        version, latest = self.table.snapshot()
        if version == clock.used_version or not set(self.neighbours) <= latest.keys():
            return False
        started = time.perf_counter()
        changed = self.estimator.step(latest, staleness(latest, clock.interval, time.time()))
        clock.interval = INTERVAL_SMOOTHING * clock.interval + (1 - INTERVAL_SMOOTHING) * (started - clock.last_step)
        clock.last_step = started
        clock.used_version = version
        self.iteration += 1
        clock.window_count += 1
        self._persist()
        clock.settled = changed is False
        if not clock.settled:  # an estimator with nothing new (a fixed point; two-level: no stage progress) waits
            publish()
            clock.last_publish = time.monotonic()
        if telemetry is not None:
            opts = self.options
            telemetry.row(self.iteration, time.perf_counter() - started, self.table.counters(),
                          opts.faults.injected_drops, len(self.table.heard_within(opts.stale_after_s)),
                          len(self.table.stale(opts.stale_after_s)), self.estimator.residual())
        return True


@dataclass
class _LoopClock:
    """The update loop's timing state: next tick, last publish, the rate window, the last ``--rate auto``
    control step, the last step's neighbour version, whether that step changed nothing, whether the
    injected pause happened, and the smoothed step interval."""

    next_tick: float
    interval: float
    last_publish: float = 0.0
    window_start: float = 0.0
    window_count: int = 0
    last_control: float = 0.0
    used_version: int = -1
    settled: bool = False  # the last step changed nothing
    paused: bool = False
    last_step: float = field(default_factory=time.perf_counter)

    def __post_init__(self) -> None:
        self.last_publish = self.window_start = self.last_control = self.next_tick
