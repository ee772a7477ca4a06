"""The asynchronous event model both in-process simulators share (``--schedule async``).

Agent i wakes up at its own rate ``r_i ~ U[1 − s, 1 + s]`` updates per time unit, each interval
jittered by a factor ``U[1 − j, 1 + j]``, so the update order is random; each message it sends is
dropped with probability p or delivered after a delay ``U[0, 2·delay]`` (time units).  One time
unit is about one update per agent.  Random draws are made in a fixed order, so a seed
reproduces a run.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.runtime.arguments import fraction_below_one, non_negative
from swarmpose.runtime.flags import flag

ASYNC = "asynchronous schedule"
WAKE, DELIVER = 0, 1


@dataclass(frozen=True)
class AsyncOptions:
    """Asynchronous schedule: rate spread s, interval jitter j, drop probability, mean delay (time units)."""

    rate_spread: float = flag(0.2, "--rate-spread", "agent rates uniform in [1-S, 1+S]", metavar="S", group=ASYNC,
                              parse=fraction_below_one)
    jitter: float = flag(0.2, "--jitter", "each update interval × U[1-J, 1+J]", metavar="J", group=ASYNC,
                         parse=fraction_below_one)
    drop: float = flag(0.0, "--drop", "message drop probability", metavar="P", group=ASYNC, parse=fraction_below_one)
    delay: float = flag(0.0, "--delay", "mean message delay, in update periods", metavar="D", group=ASYNC,
                        parse=non_negative)
    seed: int = flag(0, "--seed", "seed of the asynchronous schedule", group=ASYNC)

    def check(self) -> None:
        if not 0.0 <= self.rate_spread < 1.0 or not 0.0 <= self.jitter < 1.0:
            raise SwarmposeError("rate spread and jitter must be in [0, 1)")
        if not 0.0 <= self.drop < 1.0:
            raise SwarmposeError("drop probability must be in [0, 1)")
        if self.delay < 0.0:
            raise SwarmposeError("delay must be non-negative")


class AsyncSchedule:
    """The pending wake-ups and deliveries of ``n`` agents, in time order (module docstring)."""

    def __init__(self, options: AsyncOptions, n: int) -> None:
        options.check()
        self.options = options
        self.rng = np.random.default_rng(options.seed)
        self.period = 1.0 / (1.0 + options.rate_spread * self.rng.uniform(-1.0, 1.0, n))
        self._events: list[tuple[float, int, int, int, Any]] = []
        self._seq = 0
        for i in range(n):
            self._push(float(self.rng.uniform(0.0, self.period[i])), WAKE, i, None)

    def _push(self, at: float, kind: int, who: int, payload: Any) -> None:
        heapq.heappush(self._events, (at, self._seq, kind, who, payload))
        self._seq += 1

    def pop(self) -> tuple[float, int, int, Any]:
        """The next event: ``(time, WAKE | DELIVER, agent, payload)``."""
        at, _, kind, who, payload = heapq.heappop(self._events)
        return at, kind, who, payload

    def send(self, now: float, receiver: int, payload: Any) -> bool:
        """A message sent at ``now``: False if it is lost or will come as a later DELIVER event; True if
        the caller delivers it at once (no delay)."""
        options = self.options
        if options.drop > 0.0 and self.rng.random() < options.drop:
            return False
        if options.delay > 0.0:
            self._push(now + float(self.rng.uniform(0.0, 2.0 * options.delay)), DELIVER, receiver, payload)
            return False
        return True

    def wake_again(self, now: float, agent: int) -> None:
        """Schedule ``agent``'s next update one jittered period after ``now``."""
        gap = self.period[agent] * (1.0 + self.options.jitter * float(self.rng.uniform(-1.0, 1.0)))
        self._push(now + gap, WAKE, agent, None)
