"""Bulk-synchronous stages over neighbour-to-neighbour messages (the communication of
:mod:`swarmpose.gauss_newton.two_level.pcg`).  Transport-free.

An agent's program is a generator that yields one request per *stage*:

* ``Exchange(rows)`` — send the separator rows of a vector to the neighbour agents; the answer is
  every neighbour's rows for the agent's foreign poses, ``{b: (foreign slots, rows)}``;
* ``Gather(values)`` — contribute a few numbers; the answer is every agent's contribution, in
  team order.  Contributions are relayed: an agent passes on what it learns, so after at most
  diam(agent graph) hops everyone has all of them.  Messages still go only to the agents that
  share a measurement.

One message type carries the stage number, the agent's payload for its current stage and, when
needed, for its previous one.  Neighbours are never more than one stage apart — every stage needs
each neighbour's payload (exchange) or every agent's contribution (gather) of that stage, so
nobody finishes stage s before all its neighbours have reached it.  A receiver keeps what it
receives for its current stage and the next, so a neighbour that moved on need not repeat it.

Every piece — an agent's rows of a stage, one contribution to a gather — is sent once: in the
first message after the sender has it, and only while some neighbour has not moved past its
stage and does not already list it.  Each message carries a sequence number, the sequence number
of the newest message it has taken from each neighbour (``acks``) and what its sender holds of
its current stage (``have``: the neighbours whose rows it holds, or the contributions).  A
piece is sent again only when a neighbour has taken the message that carried it, or a later
one, and still lacks it: the runtime keeps only each neighbour's newest message, so one that
arrives while the receiver is busy can replace an earlier one unread, and a lost message is
noticed the same way.  A receiver that sees a neighbour's sequence number jump says so at once
(it publishes, with its acks), so a missed piece costs a round trip, never a result; the
runtime's heartbeat covers late subscribers.  A finished program leaves the agent in a ``done``
stage that still answers for its last payload.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from swarmpose.problem.local_graph import LocalGraph

EXCHANGE, GATHER, DONE = "exchange", "gather", "done"

T = TypeVar("T")


@dataclass(frozen=True)
class Exchange:
    """Stage request: this agent's separator rows ``(s, width)`` (``Layout.separator_ids`` order).
    ``same_width``: the neighbours' rows must have this width too (else any width is taken);
    ``precision``: ``single`` sends the rows as float32 (the program rounded them), else float64."""

    rows: np.ndarray
    same_width: bool = True
    precision: str = "double"


@dataclass(frozen=True)
class Gather:
    """Stage request: this agent's contribution ``(c,)`` to an all-gather.  ``size(agent)``, when
    given, is the length every agent's contribution must have; others are not taken."""

    values: np.ndarray
    size: Callable[[int], int] | None = None


# The answers the runner sends back into a program: to an Exchange, every neighbour's rows for the
# agent's foreign poses ``{b: (foreign slots, rows)}``; to a Gather, every agent's contribution.
Exchanged = dict[int, tuple[np.ndarray, np.ndarray]]
Gathered = list[np.ndarray]
# An agent's program (or a part of one) returning ``T``.  The answer's type depends on the kind of
# request (Exchanged or Gathered), which one send type cannot say: the send type is ``Any`` and
# the program annotates what it receives (``received: Exchanged = yield Exchange(...)``).
Program = Generator[Exchange | Gather, Any, T]


@dataclass(frozen=True)
class StagePayload:
    """What a message says about one stage: ``ids``/``rows`` (exchange; ``single``: float32 on the
    wire); ``known``, the contributions sent (gather); ``have``, what the sender holds of the stage
    (the neighbours whose rows, or the agents whose contributions)."""

    kind: str
    ids: np.ndarray | None = None
    rows: np.ndarray | None = None
    known: dict[int, np.ndarray] | None = None
    have: tuple[int, ...] | None = None
    single: bool = False


@dataclass(frozen=True)
class StageMessage:
    """An agent's message: its stage, the payload of that stage and (or None) of the previous one,
    its sequence number and ``acks`` (neighbour → sequence number of the newest message taken from
    it); once on the wire also the transport's incarnation, iteration and clock (:mod:`.messages`)."""

    id: int
    stage: int
    current: StagePayload
    previous: StagePayload | None
    inc: int = 0
    k: int = 0
    stamp: float = 0.0
    seq: int = 0
    acks: dict[int, int] = field(default_factory=dict)


# Who relays which contribution of a gather: origin → relaying agent → the neighbours it relays to.
Plan = dict[int, dict[int, tuple[int, ...]]]


def relay_plan(team: list[int], neighbours: dict[int, list[int]]) -> Plan:
    """Relays that bring every agent's contribution to every other in diam(agent graph) hops with
    few transmissions.  Every message reaches all the sender's neighbours, so an agent relaying a
    contribution serves all of them at once: for each origin, level by level of its breadth-first
    tree, the agents of level d that relay are a greedy cover of level d + 1 (most uncovered first,
    then the lowest id).  Deterministic: every agent computes the same plan from the same graph.
    With flooding (every agent relaying everything once) an agent receives each contribution from
    every neighbour; with the plan, from the few that cover it."""
    plan: Plan = {}
    for origin in team:
        level, seen = [origin], {origin}
        relays: dict[int, tuple[int, ...]] = {}
        while level:
            following = sorted({b for a in level for b in neighbours[a]} - seen)
            uncovered = set(following)
            while uncovered:
                best = min(level, key=lambda a: (-len(uncovered.intersection(neighbours[a])), a))
                served = tuple(sorted(uncovered.intersection(neighbours[best])))
                relays[best] = served
                uncovered -= set(served)
            seen |= set(following)
            level = following
        plan[origin] = relays
    return plan


def check_topology(team: list[int], lists: list[np.ndarray]) -> dict[int, list[int]]:
    """The agent graph from every agent's gathered neighbour ids (team order): ids in the team,
    symmetric and connected, else ValueError."""
    members = set(team)
    graph: dict[int, list[int]] = {}
    for a, values in zip(team, lists, strict=True):
        if np.any(values != np.round(values)) or not set(values.astype(np.int64).tolist()) <= members - {a}:
            raise ValueError(f"agent {a}'s neighbour list names agents outside the team")
        graph[a] = sorted(set(values.astype(np.int64).tolist()))
    if any(a not in graph[b] for a in team for b in graph[a]):
        raise ValueError("the gathered neighbour lists are not symmetric")
    reached, frontier = {team[0]}, [team[0]]
    while frontier:
        frontier = [b for a in frontier for b in graph[a] if b not in reached]
        reached |= set(frontier)
    if reached != members:
        raise ValueError("the gathered agent graph is not connected")
    return graph


class StageRunner:
    """Runs one agent's program against its neighbours' messages.

    :meth:`receive` every message, then :meth:`advance`, then — when it returned True — publish
    :meth:`message`.  Messages that do not fit (unknown sender, wrong kind for the stage, rows that
    do not match their ids, contributions from agents outside the team) are ignored and counted
    in :attr:`ignored`.
    """

    def __init__(self, local: LocalGraph, team: list[int], separator_ids: np.ndarray,
                 program: Program[object]) -> None:
        self.local = local
        self.team = sorted(int(a) for a in team)
        self.separator_ids = np.asarray(separator_ids, dtype=np.int64)
        self._program = program
        self._latest: dict[int, StageMessage] = {}  # each neighbour's newest message
        self._acks: dict[int, int] = {}  # sequence number of the newest message taken from each neighbour
        self._held: dict[int, dict[int, StagePayload]] = {}  # stage → neighbour → its payload, kept until used
        self._sent: dict[tuple[int, int], int] = {}  # (stage, piece) → sequence number of the last message with it
        self._gap = False  # a neighbour's sequence number jumped: publish our acks
        self._seq = 0
        self._previous: StagePayload | None = None
        self.stage = 0
        self.ignored = 0
        self.result: object = None
        self.failure: str | None = None
        self._request: Exchange | Gather | None = None
        self._known: dict[int, np.ndarray] = {}
        # relays of the gathers (:func:`relay_plan`), once the program has learnt the agent graph;
        # until then every agent relays every contribution once (flooding)
        self.plan: Plan | None = None
        self._start(lambda: next(self._program))

    @property
    def done(self) -> bool:
        return self._request is None

    def _start(self, resume: Callable[[], Exchange | Gather]) -> None:
        try:
            self._request = resume()
        except StopIteration as stop:
            self._request, self.result = None, stop.value
        except (ValueError, IndexError, ArithmeticError, np.linalg.LinAlgError) as exc:
            # numbers that passed every check still broke the maths (e.g. contributions that do not
            # fit together): stop here, keep the estimate, say why — never take the agent down
            self._request, self.failure = None, f"stage {self.stage}: {type(exc).__name__}: {exc}"
        self._known = {self.local.agent: np.asarray(self._request.values, dtype=np.float64)} \
            if isinstance(self._request, Gather) else {}

    # -- receiving ---------------------------------------------------------------------------
    def receive(self, msg: StageMessage) -> None:
        """Take a neighbour's message: note its stage, holdings and acks; keep its payloads for
        this stage and the next."""
        held = self._latest.get(msg.id)
        if msg.id not in self.local.receives:
            self.ignored += 1
            return
        if held is msg or (held is not None and (msg.stage, msg.seq) < (held.stage, held.seq)):
            return
        if msg.seq > self._acks.get(msg.id, 0) + 1:
            self._gap = True  # we missed a message: it may have carried a piece we need
        self._acks[msg.id] = max(msg.seq, self._acks.get(msg.id, 0))
        self._latest[msg.id] = msg
        for stage, payload in ((msg.stage, msg.current), (msg.stage - 1, msg.previous)):
            if payload is not None and payload.kind != DONE and self.stage <= stage <= self.stage + 1:
                self._hold(stage, msg.id, payload)

    def _hold(self, stage: int, neighbour: int, payload: StagePayload) -> None:
        held = self._held.setdefault(stage, {})
        before = held.get(neighbour)
        if payload.kind == GATHER and before is not None and before.kind == GATHER:
            # contributions accumulate over a neighbour's messages of one stage (the first copy stays)
            payload = StagePayload(GATHER, known={**(payload.known or {}), **(before.known or {})}, have=payload.have)
        held[neighbour] = payload

    # -- completing stages ---------------------------------------------------------------------
    def _payload(self, neighbour: int, kind: str) -> StagePayload | None:
        held = self._held.get(self.stage, {})
        payload = held.get(neighbour)
        if payload is not None and payload.kind != kind:
            self.ignored += 1
            del held[neighbour]
            return None
        return payload

    def _exchanged(self, request: Exchange) -> Exchanged | None:
        out: Exchanged = {}
        for b in self.local.neighbours:
            payload = self._payload(b, EXCHANGE)
            if payload is None:
                return None
            # an exchange payload always has ids and rows (the decoder and _own_payload build it so)
            assert payload.ids is not None and payload.rows is not None
            width_ok = not request.same_width or payload.rows.shape[1] == request.rows.shape[1]
            slots = self.local.foreign_slots(payload.ids)
            mine = slots >= 0
            # rows of the wrong width, or not every pose we need from it
            if payload.rows.shape[0] != payload.ids.size or not width_ok or \
                    np.count_nonzero(mine) < self.local.receives[b].size:
                self.ignored += 1
                del self._held[self.stage][b]
                return None
            out[b] = (slots[mine], payload.rows[mine])
        return out

    def _gathered(self, request: Gather) -> Gathered | None:
        for b in self.local.neighbours:
            payload = self._payload(b, GATHER)
            if payload is None:
                continue
            # a gather payload always has its contributions (the decoder and _own_payload build it so)
            assert payload.known is not None
            for origin, values in payload.known.items():
                if origin in self._known:
                    continue
                size = request.size
                if origin not in self.team or (size is not None and values.size != size(origin)):
                    self.ignored += 1
                    continue
                self._known[origin] = values
            self._held[self.stage][b] = StagePayload(GATHER, known={}, have=payload.have)
        if len(self._known) < len(self.team):
            return None
        return [self._known[a] for a in self.team]

    def advance(self) -> bool:
        """Complete as many stages as the held messages allow; whether there is something to send
        (a new stage or contribution, a piece a neighbour lacks, a missed message to report)."""
        before = (self.stage, len(self._known))
        while self._request is not None:  # not done
            request = self._request
            answer = self._exchanged(request) if isinstance(request, Exchange) else self._gathered(request)
            if answer is None:
                break
            self._previous = self._own_payload()
            self.stage += 1
            self._held = {s: v for s, v in self._held.items() if s >= self.stage}
            self._sent = {key: seq for key, seq in self._sent.items() if key[0] >= self.stage - 1}
            self._start(functools.partial(self._program.send, answer))
        return (self.stage, len(self._known)) != before or self._gap or self._resend_due()

    # -- sending -------------------------------------------------------------------------------
    def _own_payload(self) -> StagePayload:
        if self._request is None:
            return StagePayload(DONE)
        if isinstance(self._request, Exchange):
            have = tuple(b for b in self.local.neighbours if b in self._held.get(self.stage, {}))
            return StagePayload(EXCHANGE, ids=self.separator_ids, rows=np.asarray(self._request.rows, dtype=np.float64),
                                have=have, single=self._request.precision == "single")
        return StagePayload(GATHER, known=dict(self._known), have=tuple(sorted(self._known)))

    def _pieces(self, payload: StagePayload) -> list[int]:
        """The pieces of a payload: the sender itself for exchange rows, the origins of contributions."""
        if payload.kind == EXCHANGE:
            return [self.local.agent]
        return list(payload.known or {}) if payload.kind == GATHER else []

    def _needed(self, stage: int, piece: int, relayed: bool) -> bool:
        """Whether a neighbour still needs ``piece`` of ``stage`` from us: never sent and some
        neighbour not past the stage does not list it — for a relayed contribution, once a
        :attr:`plan` is set, one of the neighbours we relay it to — or a neighbour took the message
        that carried it (or a later one) and still lacks it."""
        sent = self._sent.get((stage, piece))
        targets = self.local.neighbours
        if sent is None and relayed and self.plan is not None:
            targets = list(self.plan.get(piece, {}).get(self.local.agent, ()))
        for b in targets:
            msg = self._latest.get(b)
            if msg is not None and msg.stage > stage:
                continue
            listed = msg is not None and msg.stage == stage and piece in (msg.current.have or ())
            if listed:
                continue
            if sent is None:
                return True
            if msg is not None and msg.stage == stage and msg.acks.get(self.local.agent, 0) >= sent:
                return True
        return False

    def _resend_due(self) -> bool:
        own = [(self.stage, self._own_payload())] + ([(self.stage - 1, self._previous)] if self._previous else [])
        return any(self._sent.get((stage, piece)) is not None and self._needed(stage, piece, payload.kind == GATHER)
                   for stage, payload in own for piece in self._pieces(payload))

    def _outgoing(self, stage: int, payload: StagePayload, current: bool) -> StagePayload | None:
        """The part of one of our payloads to send now (module docstring); records what it carries."""
        if payload.kind == DONE:
            return payload
        pieces = [p for p in self._pieces(payload)
                  if (current and payload.kind == EXCHANGE) or self._needed(stage, p, payload.kind == GATHER)]
        for piece in pieces:
            self._sent[(stage, piece)] = self._seq
        if payload.kind == EXCHANGE:
            return payload if pieces else None
        if not pieces and not current:
            return None
        assert payload.known is not None  # our own gather payload (_own_payload) has its contributions
        return StagePayload(GATHER, known={a: payload.known[a] for a in pieces}, have=payload.have)

    def message(self) -> StageMessage:
        """The message to send now (to every neighbour agent): this stage's payload, as much of the
        previous stage's as a neighbour still needs, our sequence number and acks."""
        self._seq += 1
        self._gap = False
        current = self._outgoing(self.stage, self._own_payload(), current=True)
        assert current is not None  # the current payload always goes out (gathers at least with `have`)
        previous = self._outgoing(self.stage - 1, self._previous, current=False) if self._previous else None
        return StageMessage(self.local.agent, self.stage, current, previous, seq=self._seq, acks=dict(self._acks))
