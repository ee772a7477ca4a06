"""Bulk-synchronous stages over neighbour-to-neighbour messages (the communication of
:mod:`swarmpose.gauss_newton.two_level.pcg`).  Transport-free.

An agent's program is a generator that yields one request per *stage*:

* ``Exchange(rows)`` — send the separator rows of a vector to the neighbour agents; the answer is
  every neighbour's rows for the agent's foreign poses, ``{b: (foreign slots, rows)}``;
* ``Gather(values)`` — contribute a few numbers; the answer is every agent's contribution, in
  team order.  Contributions are relayed: an agent's message carries every contribution of the
  stage it knows, so after at most diam(agent graph) hops everyone has all of them.  Messages
  still go only to the agents that share a measurement.

One message type carries the stage number, the agent's payload for its current stage and the
complete payload of its previous stage.  Neighbours are never more than one stage apart — every
stage needs each neighbour's payload (exchange) or every agent's contribution (gather) of that
stage, so nobody finishes stage s before all its neighbours have reached it — hence a receiver
at stage s finds what it needs in the current part of a message of stage s or the previous part
of one of stage s + 1, and keeping only the newest message of each neighbour (the runtime's
table) loses nothing.  Lost messages only delay: the agent's latest message is re-sent (the
runtime's heartbeat).  A finished program leaves the agent in a ``done`` stage whose message
still carries its last payload, for the neighbours still completing it.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from swarmpose.problem.local_graph import LocalGraph

EXCHANGE, GATHER, DONE = "exchange", "gather", "done"

T = TypeVar("T")


@dataclass(frozen=True)
class Exchange:
    """Stage request: this agent's separator rows ``(s, width)`` (``Layout.separator_ids`` order).
    ``same_width``: the neighbours' rows must have this width too (else any width is taken).
    ``precision``: ``single`` sends the rows as float32 — the program rounded them already and
    computes with the rounded values — else float64."""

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
    wire); ``known``, the contributions sent, and ``have``, every agent whose contribution the
    sender holds (gather)."""

    kind: str
    ids: np.ndarray | None = None
    rows: np.ndarray | None = None
    known: dict[int, np.ndarray] | None = None
    have: tuple[int, ...] | None = None
    single: bool = False


@dataclass(frozen=True)
class StageMessage:
    """An agent's message: its stage, the payload of that stage and of the previous one; once on
    the wire also the transport's incarnation, iteration and clock (:mod:`.messages`)."""

    id: int
    stage: int
    current: StagePayload
    previous: StagePayload | None
    inc: int = 0
    k: int = 0
    stamp: float = 0.0


# Who relays which gather contribution: ``plan[origin][relay]`` = the neighbours of ``relay`` it
# brings ``origin``'s contribution to (:func:`relay_plan`).
Plan = dict[int, dict[int, tuple[int, ...]]]


def relay_plan(team: list[int], neighbours: dict[int, list[int]]) -> Plan:
    """Relays that bring every agent's contribution to every other in diam(agent graph) hops with
    few transmissions.  Every message reaches all the sender's neighbours, so an agent relaying a
    contribution serves all of them at once: for each origin, level by level of its breadth-first
    tree, the agents of level d that relay are a greedy cover of level d + 1 (most uncovered first,
    then the lowest id).  Deterministic: every agent computes the same plan from the same graph.
    ``docs/distributed.md`` measures what it saves against flooding (every agent relaying every
    contribution)."""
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
    """Runs one agent's program against its neighbours' latest :class:`StageMessage`.

    :meth:`receive` every message, then :meth:`advance`, then publish :meth:`message`.  Messages
    that do not fit (unknown sender, wrong kind for the stage, rows that do not match their ids,
    contributions from agents outside the team) are ignored and counted in :attr:`ignored`.
    """

    def __init__(self, local: LocalGraph, team: list[int], separator_ids: np.ndarray,
                 program: Program[object]) -> None:
        self.local = local
        self.team = sorted(int(a) for a in team)
        self.separator_ids = np.asarray(separator_ids, dtype=np.int64)
        self._program = program
        self._inbox: dict[int, StageMessage] = {}
        self._previous: StagePayload | None = None
        self.stage = 0
        self.ignored = 0
        self.result: object = None
        self.failure: str | None = None
        self._request: Exchange | Gather | None = None
        self._known: dict[int, np.ndarray] = {}
        self.plan: Plan | None = None  # None: every agent relays every contribution (flooding)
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

    def receive(self, msg: StageMessage) -> None:
        """Keep the newest message of each neighbour agent (by stage)."""
        held = self._inbox.get(msg.id)
        if msg.id not in self.local.receives:
            self.ignored += 1
        elif held is None or msg.stage >= held.stage:
            self._inbox[msg.id] = msg

    def _payload(self, neighbour: int) -> StagePayload | None:
        msg = self._inbox.get(neighbour)
        if msg is None:
            return None
        payload = msg.current if msg.stage == self.stage else msg.previous if msg.stage == self.stage + 1 else None
        if payload is None:
            return None
        if payload.kind != (EXCHANGE if isinstance(self._request, Exchange) else GATHER):
            self.ignored += 1
            return None
        return payload

    def _exchanged(self, request: Exchange) -> Exchanged | None:
        out: Exchanged = {}
        for b in self.local.neighbours:
            payload = self._payload(b)
            if payload is None:
                return None
            # an exchange payload always has ids and rows (the decoder and _own_payload build it so)
            assert payload.ids is not None and payload.rows is not None
            width_ok = not request.same_width or payload.rows.shape[1] == request.rows.shape[1]
            if payload.rows.shape[0] != payload.ids.size or not width_ok:
                self.ignored += 1
                return None
            slots = self.local.foreign_slots(payload.ids)
            mine = slots >= 0
            wanted = self.local.receives[b]
            if np.count_nonzero(mine) < wanted.size:  # it did not send every pose we need from it
                self.ignored += 1
                return None
            out[b] = (slots[mine], payload.rows[mine])
        return out

    def _gathered(self, request: Gather) -> Gathered | None:
        for b in self.local.neighbours:
            payload = self._payload(b)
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
        if len(self._known) < len(self.team):
            return None
        return [self._known[a] for a in self.team]

    def advance(self) -> bool:
        """Complete as many stages as the held messages allow; whether anything new is to be sent."""
        before = (self.stage, len(self._known))
        while self._request is not None:  # not done
            request = self._request
            answer = self._exchanged(request) if isinstance(request, Exchange) else self._gathered(request)
            if answer is None:
                break
            self._previous = self._own_payload()
            self.stage += 1
            self._start(functools.partial(self._program.send, answer))
        return (self.stage, len(self._known)) != before

    def _own_payload(self) -> StagePayload:
        if self._request is None:
            return StagePayload(DONE)
        if isinstance(self._request, Exchange):
            return StagePayload(EXCHANGE, ids=self.separator_ids, rows=np.asarray(self._request.rows, dtype=np.float64),
                                single=self._request.precision == "single")
        return StagePayload(GATHER, known=dict(self._known), have=tuple(sorted(self._known)))

    def _trimmed(self, payload: StagePayload, stage: int) -> StagePayload:
        """A gather payload cut to the contributions some neighbour still lacks: one that has not
        been heard at ``stage`` lacks all, one heard there lacks what its ``have`` does not list,
        one heard past it lacks none.  (Re-sent at every heartbeat, the full set of a large gather
        — E's block rows — swamped the router on garage in 16 agents.)"""
        if payload.kind != GATHER:
            return payload
        assert payload.known is not None  # our own gather payload (_own_payload) has its contributions
        lacking: dict[int, set[int] | None] = {}  # neighbour -> what it lacks (None: all)
        for b in self.local.neighbours:
            msg = self._inbox.get(b)
            if msg is None or msg.stage < stage:
                lacking[b] = None
            elif msg.stage == stage:
                has = msg.current.have if msg.current.kind == GATHER and msg.current.have is not None else ()
                lacking[b] = payload.known.keys() - set(has)
        def wanted(origin: int) -> bool:
            return any(b in lacking and (lacking[b] is None or origin in lacking[b])  # type: ignore[operator]
                       for b in self._served(origin))

        known = {a: v for a, v in payload.known.items() if wanted(a)}
        return StagePayload(GATHER, known=known, have=payload.have)

    def _served(self, origin: int) -> Sequence[int]:
        """The neighbours this agent brings ``origin``'s contributions to: all of them, or the plan's."""
        if self.plan is None or origin == self.local.agent:
            return self.local.neighbours
        return self.plan.get(origin, {}).get(self.local.agent, ())

    def message(self) -> StageMessage:
        """The message to send now (to every neighbour agent): this stage's payload and, while
        some neighbour has not been heard past it, the previous stage's — gathers cut to what the
        neighbours still lack."""
        lagging = any(b not in self._inbox or self._inbox[b].stage < self.stage for b in self.local.neighbours)
        previous = self._trimmed(self._previous, self.stage - 1) if lagging and self._previous is not None else None
        return StageMessage(self.local.agent, self.stage, self._trimmed(self._own_payload(), self.stage), previous)
