"""An agent's view of its neighbours: latest accepted states, staleness, receive counters.

Everything received on a neighbour's ``state`` key goes through :meth:`NeighbourTable.offer`
on Zenoh's threads.  A message is accepted only if it decodes and validates
(:mod:`swarmpose.runtime.wire`), comes from a neighbour, and is not older than the last accepted one:
the same or a higher iteration of the same incarnation (a neighbour republishes its
iteration while it waits), or a new incarnation stamped later (a restarted neighbour).
Anything else is dropped and counted by reason; an accepted message replaces the
neighbour's entry and nothing else, so a rejected one never touches the estimate.  The time an
accepted message took (arrival − the sender's stamp) feeds the ``--rate auto`` rule
(:mod:`swarmpose.runtime.pacing`).
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

from swarmpose.runtime import wire
from swarmpose.runtime.pacing import QueueDelays

# A state decoder: (payload, id from the key) -> a message with ``inc``, ``k`` and ``stamp``, or Rejected.
Decoder = Callable[[bytes, int], Any]


def is_newer(msg: Any, last: Any) -> bool:
    """The replay rule: the same or a higher iteration of the same incarnation, or a new
    incarnation stamped later (a restarted sender)."""
    return bool(msg.k >= last.k if msg.inc == last.inc else msg.stamp > last.stamp)


class NeighbourTable:
    """Latest accepted state of each neighbour, with counters; safe across threads."""

    def __init__(self, neighbours: list[int], decode: Decoder,
                 on_accept: Callable[[int, Any], None] | None = None) -> None:
        self._lock = threading.Lock()
        self._decode = decode
        self._on_accept = on_accept
        self._latest: dict[int, Any] = {}
        self._payloads: dict[int, bytes] = {}
        self._received_at: dict[int, float] = {}
        self.neighbours = set(neighbours)
        self.received = 0
        self.bytes = 0
        self.dropped: Counter[str] = Counter()
        self.version = 0
        self._delays = QueueDelays()

    def offer(self, key_id: int, payload: bytes) -> bool:
        """Validate and store one received state payload; True if it was accepted."""
        msg = self._decode(payload, key_id)
        with self._lock:
            self.received += 1
            self.bytes += len(payload)
            if isinstance(msg, wire.Rejected):
                self.dropped[msg.reason] += 1
                return False
            if key_id not in self.neighbours:
                self.dropped["unknown_sender"] += 1
                return False
            last = self._latest.get(key_id)
            if last is not None and not is_newer(msg, last):
                self.dropped["replay"] += 1
                return False
            now = time.monotonic()
            self._latest[key_id] = msg
            self._payloads[key_id] = payload
            self._received_at[key_id] = now
            self.version += 1
            if self._on_accept is not None:
                self._on_accept(key_id, msg)
            if msg.stamp > 0:  # a stamp of 0 is an estimator that does not stamp its states
                self._delays.add(key_id, time.time() - msg.stamp, now)
            return True

    def restore_counters(self, counters: dict[str, Any]) -> None:
        """Continue the receive counters of a previous run (a state file's); bad entries are skipped."""
        with self._lock:
            for name in ("received", "bytes"):
                value = counters.get(name)
                if isinstance(value, int) and value >= 0:
                    setattr(self, name, getattr(self, name) + value)
            dropped = counters.get("dropped")
            for reason, count in (dropped.items() if isinstance(dropped, dict) else ()):
                if isinstance(reason, str) and isinstance(count, int) and count >= 0:
                    self.dropped[reason] += count

    def count_drop(self, reason: str) -> None:
        with self._lock:
            self.dropped[reason] += 1

    def snapshot(self) -> tuple[int, dict[int, Any]]:
        """The number of states accepted so far and a copy of the latest ones."""
        with self._lock:
            return self.version, dict(self._latest)

    def queue_delays(self) -> list[float]:
        """The queueing delays (s) of the states accepted since the last call (:class:`~.pacing.QueueDelays`)."""
        with self._lock:
            return self._delays.take()

    def held_payload(self, neighbour: int) -> bytes | None:
        """The last accepted payload of ``neighbour`` as received (served to it when it restarts)."""
        with self._lock:
            return self._payloads.get(neighbour)

    def heard_within(self, seconds: float) -> list[int]:
        """Neighbours whose last accepted message is younger than ``seconds``."""
        now = time.monotonic()
        with self._lock:
            return sorted(j for j, t in self._received_at.items() if now - t <= seconds)

    def stale(self, seconds: float) -> list[int]:
        """Neighbours not heard from for more than ``seconds`` (their last value is still used)."""
        now = time.monotonic()
        with self._lock:
            return sorted(j for j in self.neighbours if now - self._received_at.get(j, -float("inf")) > seconds)

    def counters(self) -> dict:
        with self._lock:
            return {"received": self.received, "bytes": self.bytes, "dropped": dict(self.dropped)}
