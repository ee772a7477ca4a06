"""Taking up a restarted agent's estimate again: what its neighbours hold for it.

Every agent serves, on each neighbour's own ``state`` key, the last state it accepted from
that neighbour (:meth:`swarmpose.runtime.neighbours.NeighbourTable.held_payload`).  A
starting agent queries its own key and keeps asking, round after round of its start-up
round, until it knows the answer: a neighbour that holds a state has answered (``resumed``),
or every neighbour has answered that it holds none (``none held``), or the start-up round's
time is up (``timed out``: some neighbour never answered).  So the outcome never depends on
whether the neighbours' queryables were reachable at the moment of the first query (they are
not, right after a session opens on a busy machine, or while a neighbour is frozen).

For that a neighbour must answer explicitly: a held state is an ordinary reply with the
holder's id as its attachment, and "I hold nothing for you" is an error reply
(``Query.reply_err``) whose payload is the holder's id.  Both carry the id as decimal ASCII
(:func:`holder_tag`), which is all the asker needs to know who answered.  The query asks for
every reply (no consolidation): Zenoh's default keeps only one reply per key, and every
holder answers on the same key.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import zenoh

from swarmpose.runtime import wire
from swarmpose.runtime.neighbours import Decoder, is_newer

PENDING, RESUMED, NONE_HELD, TIMED_OUT, DISABLED = "pending", "resumed", "none held", "timed out", "disabled"
MAX_TAG_BYTES = 12


def holder_tag(agent: int) -> bytes:
    """How a neighbour names itself in its answer: its id in decimal ASCII."""
    return str(agent).encode()


def holder_of(tag: bytes | None) -> int | None:
    """The holder id in an answer's tag, or None when it is missing or malformed."""
    if tag is None or not 0 < len(tag) <= MAX_TAG_BYTES or not tag.isdigit():
        return None
    return int(tag)


class Resumption:
    """What a starting agent learnt from its neighbours about its own last state.

    :meth:`take` reads the replies of one query; :attr:`settled` says whether the start-up
    round may stop asking; :attr:`best` is the newest valid copy (the replay rule:
    :func:`~swarmpose.runtime.neighbours.is_newer`), if any;
    :meth:`report` is the ``resume`` entry of the agent's status.
    """

    def __init__(self, agent: int, neighbours: list[int], decode: Decoder, enabled: bool = True) -> None:
        self.agent = agent
        self.asked = sorted(neighbours) if enabled else []
        self.decode = decode
        self.outcome = PENDING if enabled else DISABLED
        self.answered: set[int] = set()
        self.held_by: set[int] = set()
        self.best: Any = None
        self.rounds = 0
        self.source: str | None = None  # what the agent took up: "neighbours", "state file" or "none"

    @property
    def settled(self) -> bool:
        return self.outcome != PENDING

    def take(self, replies: Iterable[zenoh.Reply], count_drop: Callable[[str], None]) -> None:
        """Read one query's replies (blocks until the query is done) and settle if they decide it."""
        self.rounds += 1
        for reply in replies:
            if reply.ok is not None:
                self._held(holder_of(_bytes(reply.ok.attachment)), reply.ok.payload.to_bytes(), count_drop)
            elif reply.err is not None:
                holder = holder_of(_bytes(reply.err.payload))
                if holder in self.asked:
                    self.answered.add(holder)
        if self.best is not None:
            self.outcome = RESUMED
        elif self.answered >= set(self.asked):
            self.outcome = NONE_HELD

    def _held(self, holder: int | None, payload: bytes, count_drop: Callable[[str], None]) -> None:
        if holder not in self.asked:
            count_drop("resume_unknown_holder")
            return
        assert holder is not None  # in self.asked
        self.answered.add(holder)
        msg = self.decode(payload, self.agent)
        if isinstance(msg, wire.Rejected):
            count_drop(f"resume_{msg.reason}")
            return
        self.held_by.add(holder)
        if self.best is None or not is_newer(self.best, msg):
            self.best = msg

    def time_out(self) -> None:
        """The start-up round is over without an answer from every neighbour."""
        if not self.settled:
            self.outcome = TIMED_OUT

    def report(self) -> dict[str, Any]:
        """``{"outcome", "asked", "answered", "held_by", "rounds", "source"}`` (status ``resume``)."""
        return {"outcome": self.outcome, "asked": self.asked, "answered": sorted(self.answered),
                "held_by": sorted(self.held_by), "rounds": self.rounds, "source": self.source}


def _bytes(value: zenoh.ZBytes | None) -> bytes | None:
    return None if value is None else value.to_bytes()
