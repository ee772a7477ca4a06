"""Bulk-synchronous stages over neighbour-to-neighbour messages (the communication of
:mod:`swarmpose.gauss_newton.two_level.pcg`).  Transport-free.

An agent's program is a generator that yields one request per *stage*:

* ``Exchange(rows)`` — send the separator rows of a vector to the neighbour agents; the answer is
  every neighbour's rows for the agent's foreign poses, ``{b: (foreign slots, rows)}``;
* ``Gather(values)`` — contribute a few numbers; the answer is every agent's contribution, in
  team order.  Contributions are relayed along a plan (:func:`relay_plan`; before it is known,
  by every agent), so after diam(agent graph) hops everyone has all of them.  Messages still go
  only to the agents that share a measurement.

One message type carries the stage number, the agent's payload for its current stage and what
of its previous stage's a neighbour may still lack.  Neighbours are never more than one stage
apart — every stage needs each neighbour's payload (exchange) or every agent's contribution
(gather) of that stage, so nobody finishes stage s before all its neighbours have reached it —
so a receiver keeps what messages bring for its stage and the next, and needs every message it
was sent, not only the newest (the runtime hands it every accepted one).  A message carries each
piece — the sender's rows of a stage, one contribution — once; a *full* message (the heartbeat's)
again everything some neighbour may lack, which repairs a lost one.  A finished program leaves the
agent in a ``done`` stage whose message still carries what its neighbours may lack of its last
payload.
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
    """Runs one agent's program against every message its neighbours send.

    :meth:`receive` every message (in the order they arrived), then :meth:`advance`, then publish
    :meth:`message`.  The runner keeps what each message brings for its current stage and the
    next — a neighbour's rows, the contributions to a gather — so a message replaced by a newer
    one loses nothing, and a message only carries what the sender has not sent yet (``full``:
    everything some neighbour may still lack, for the heartbeat).  Messages that do not fit
    (unknown sender, wrong kind for the stage, rows that do not match their ids, contributions
    from agents outside the team) are ignored and counted in :attr:`ignored`.
    """

    def __init__(self, local: LocalGraph, team: list[int], separator_ids: np.ndarray,
                 program: Program[object]) -> None:
        self.local = local
        self.team = sorted(int(a) for a in team)
        self.separator_ids = np.asarray(separator_ids, dtype=np.int64)
        self._program = program
        self._heard: dict[int, StageMessage] = {}  # each neighbour's newest message (by stage)
        self._early: list[tuple[int, StagePayload]] = []  # neighbours' payloads of the next stage
        self._rows: Exchanged = {}  # the neighbours' rows of the current exchange
        self._previous: StagePayload | None = None
        self._sent: set[int] = set()  # contributions of the current stage sent (exchange: this agent's rows)
        self._previous_sent: set[int] = set()
        self.stage = 0
        self.ignored = 0
        self.result: object = None
        self.failure: str | None = None
        self._request: Exchange | Gather | None = None
        self._known: dict[int, np.ndarray] = {}
        self.plan: Plan | None = None  # None: every agent relays every contribution (flooding)
        self._start(lambda: next(self._program))
        self._advanced = (self.stage, len(self._known))  # at the last advance (receive adds contributions)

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
        self._rows = {}
        early, self._early = self._early, []
        for b, payload in early:
            self._take(b, payload)

    def receive(self, msg: StageMessage) -> None:
        """Keep what ``msg`` brings for the current stage and the next, and the newest stage heard."""
        if msg.id not in self.local.receives:
            self.ignored += 1
            return
        held = self._heard.get(msg.id)
        if held is None or msg.stage >= held.stage:
            self._heard[msg.id] = msg
        for stage, payload in ((msg.stage, msg.current), (msg.stage - 1, msg.previous)):
            if payload is None or self._request is None:
                continue
            if stage == self.stage:
                self._take(msg.id, payload)
            elif stage == self.stage + 1:
                self._early.append((msg.id, payload))

    def _take(self, b: int, payload: StagePayload) -> None:
        """Keep neighbour ``b``'s payload of the current stage, if it fits."""
        request = self._request
        if request is None or payload.kind == DONE:
            return
        if payload.kind != (EXCHANGE if isinstance(request, Exchange) else GATHER):
            self.ignored += 1
        elif isinstance(request, Exchange):
            self._take_rows(b, payload, request)
        else:
            assert payload.known is not None  # a gather payload always has its contributions (decoder)
            for origin, values in payload.known.items():
                size = request.size
                if origin in self._known:
                    continue
                if origin not in self.team or (size is not None and values.size != size(origin)):
                    self.ignored += 1
                else:
                    self._known.setdefault(origin, values)

    def _take_rows(self, b: int, payload: StagePayload, request: Exchange) -> None:
        if payload.rows is None or b in self._rows:  # rows sent before, or already held
            return
        assert payload.ids is not None  # the decoder gives an exchange payload's rows with their ids
        width_ok = not request.same_width or payload.rows.shape[1] == request.rows.shape[1]
        if payload.rows.shape[0] != payload.ids.size or not width_ok:
            self.ignored += 1
            return
        slots = self.local.foreign_slots(payload.ids)
        mine = slots >= 0
        if np.count_nonzero(mine) < self.local.receives[b].size:  # it did not send every pose we need from it
            self.ignored += 1
            return
        self._rows[b] = (slots[mine], payload.rows[mine])

    def _answer(self) -> Exchanged | Gathered | None:
        if isinstance(self._request, Exchange):
            return dict(self._rows) if len(self._rows) == len(self.local.neighbours) else None
        if len(self._known) < len(self.team):
            return None
        return [self._known[a] for a in self.team]

    def advance(self) -> bool:
        """Complete as many stages as the held payloads allow; whether anything new is to be sent."""
        while self._request is not None:  # not done
            answer = self._answer()
            if answer is None:
                break
            self._previous, self._previous_sent = self._own_payload(), self._sent
            self._sent = set()
            self.stage += 1
            self._start(functools.partial(self._program.send, answer))
        before, self._advanced = self._advanced, (self.stage, len(self._known))
        return self._advanced != before

    def _own_payload(self) -> StagePayload:
        if self._request is None:
            return StagePayload(DONE)
        if isinstance(self._request, Exchange):
            return StagePayload(EXCHANGE, ids=self.separator_ids, rows=np.asarray(self._request.rows, dtype=np.float64),
                                single=self._request.precision == "single")
        return StagePayload(GATHER, known=dict(self._known), have=tuple(sorted(self._known)))

    def _lacking(self, stage: int, known: dict[int, np.ndarray]) -> dict[int, set[int] | None]:
        """What each neighbour may lack of ``stage``'s pieces, as far as its newest message tells:
        everything (None) before it reached the stage, nothing past it, at it the contributions
        (gather) its ``have`` does not list, or its rows (exchange: None)."""
        lacking: dict[int, set[int] | None] = {}
        for b in self.local.neighbours:
            msg = self._heard.get(b)
            if msg is None or msg.stage < stage:
                lacking[b] = None
            elif msg.stage == stage:
                has = msg.current.have if msg.current.kind == GATHER and msg.current.have is not None else None
                lacking[b] = None if has is None else known.keys() - set(has)
        return lacking

    def _trimmed(self, payload: StagePayload, stage: int, sent: set[int], full: bool) -> StagePayload:
        """``payload`` of ``stage`` cut to what some neighbour may still lack (:meth:`_lacking`)
        and, unless ``full``, to what has not been sent yet; the pieces it keeps join ``sent``.
        An exchange's rows are one piece (key: this agent), a gather's contributions one each.
        (Re-sent at every message, large gathers — E's block rows — and the previous stage's rows
        multiplied an agent's traffic.)"""
        if payload.kind == DONE:
            return payload
        me = self.local.agent
        lacking = self._lacking(stage, payload.known or {})
        if payload.kind == EXCHANGE:
            keep = any(lacking.get(b, set()) is None for b in self.local.neighbours) and (full or me not in sent)
            if keep:
                sent.add(me)
            return payload if keep else StagePayload(EXCHANGE, single=payload.single)
        assert payload.known is not None  # our own gather payload (_own_payload) has its contributions

        def wanted(origin: int) -> bool:
            return (full or origin not in sent) and any(
                b in lacking and (lacking[b] is None or origin in lacking[b])  # type: ignore[operator]
                for b in self._served(origin))

        known = {a: v for a, v in payload.known.items() if wanted(a)}
        sent.update(known)
        return StagePayload(GATHER, known=known, have=payload.have)

    def _served(self, origin: int) -> Sequence[int]:
        """The neighbours this agent brings ``origin``'s contributions to: all of them, or the plan's."""
        if self.plan is None or origin == self.local.agent:
            return self.local.neighbours
        return self.plan.get(origin, {}).get(self.local.agent, ())

    def message(self, full: bool = False) -> StageMessage:
        """The message to send now (to every neighbour agent): this stage's payload and, while
        some neighbour has not been heard past it, the previous stage's — each cut to what some
        neighbour may lack and, unless ``full`` (the heartbeat, which repairs a lost message), to
        what no earlier message carried."""
        previous = None
        if self._previous is not None and any(b not in self._heard or self._heard[b].stage < self.stage
                                              for b in self.local.neighbours):
            previous = self._trimmed(self._previous, self.stage - 1, self._previous_sent, full)
        current = self._trimmed(self._own_payload(), self.stage, self._sent, full)
        return StageMessage(self.local.agent, self.stage, current, previous)
