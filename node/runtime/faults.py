"""Fault injection on an agent's receive path and loop (``--loss``, ``--delay``, ``--pause-after``).

Faults are built into the agent so that every fault scenario is one command a user can
rerun: :class:`ReceiveFaults` drops each received state message with probability ``loss``
and holds the others back by ``delay ± jitter``; :class:`Pause` freezes the loop (no update,
no publish) for a while after a given iteration.  Injected drops are counted apart from
validation drops.
"""

from __future__ import annotations

import heapq
import threading
import time
from dataclasses import dataclass

import numpy as np

from swarmpose.errors import SwarmposeError


@dataclass(frozen=True)
class Delay:
    """Delay of received messages: ``mean_s ± jitter_s`` (uniform), never negative."""

    mean_s: float = 0.0
    jitter_s: float = 0.0

    @staticmethod
    def parse(text: str) -> Delay:
        """``MS`` or ``MS:JITTER`` in milliseconds."""
        try:
            parts = [float(p) for p in text.split(":")]
        except ValueError:
            raise SwarmposeError(f"--delay {text!r}: expected MS or MS:JITTER (milliseconds)") from None
        if len(parts) not in (1, 2) or any(p < 0 for p in parts):
            raise SwarmposeError(f"--delay {text!r}: expected non-negative MS or MS:JITTER")
        return Delay(parts[0] / 1000.0, (parts[1] if len(parts) == 2 else 0.0) / 1000.0)


@dataclass(frozen=True)
class Pause:
    """Stop updating and publishing for ``seconds`` once iteration ``after`` is reached."""

    after: int
    seconds: float

    @staticmethod
    def parse(text: str) -> Pause:
        """``K:SECONDS``."""
        try:
            k, seconds = text.split(":")
            pause = Pause(int(k), float(seconds))
        except ValueError:
            raise SwarmposeError(f"--pause-after {text!r}: expected K:SECONDS") from None
        if pause.after < 0 or pause.seconds < 0:
            raise SwarmposeError(f"--pause-after {text!r}: K and SECONDS must be non-negative")
        return pause


class ReceiveFaults:
    """Loss and delay applied to received payloads before they reach the neighbour table."""

    def __init__(self, loss: float = 0.0, delay: Delay = Delay(), seed: int | None = None) -> None:
        if not 0.0 <= loss < 1.0:
            raise SwarmposeError(f"--loss must be in [0, 1), got {loss}")
        self.loss = loss
        self.delay = delay
        self._rng = np.random.default_rng(seed)
        self._lock = threading.Lock()
        self._held: list[tuple[float, int, int, bytes]] = []
        self._sequence = 0
        self.injected_drops = 0

    @property
    def active(self) -> bool:
        return self.loss > 0.0 or self.delaying

    @property
    def delaying(self) -> bool:
        """Whether received payloads are held back (released by :meth:`due`)."""
        return self.delay.mean_s > 0.0 or self.delay.jitter_s > 0.0

    def admit(self, key_id: int, payload: bytes) -> bool:
        """True if the payload goes through now; False if it was dropped or is held back."""
        with self._lock:
            if self.loss > 0.0 and self._rng.random() < self.loss:
                self.injected_drops += 1
                return False
            if self.delay.mean_s == 0.0 and self.delay.jitter_s == 0.0:
                return True
            wait = max(0.0, self.delay.mean_s + self._rng.uniform(-1.0, 1.0) * self.delay.jitter_s)
            self._sequence += 1
            heapq.heappush(self._held, (time.monotonic() + wait, self._sequence, key_id, payload))
            return False

    def due(self) -> list[tuple[int, bytes]]:
        """Held payloads whose delay has passed, in release order."""
        now = time.monotonic()
        out = []
        with self._lock:
            while self._held and self._held[0][0] <= now:
                _, _, key_id, payload = heapq.heappop(self._held)
                out.append((key_id, payload))
        return out
