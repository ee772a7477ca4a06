"""``--rate auto``: an agent's update rate from what it sees of its own deliveries.

An agent's iteration costs its neighbours one delivered message each, and on a machine that runs the
whole team those deliveries are the work (docs/consensus.md, "Hot path"): a team asked for more
updates than the machine carries does not converge sooner, its messages queue up at the router and at
the receivers, arrive late and in bursts, and are dropped (docs/consensus.md, "Rate").  Queues show as
*delay*.  So every agent measures, for each neighbour state it accepts, how long the message took —
its arrival time minus the sender's stamp — less the least such time seen from that sender in the
last ``BASE_WINDOW_S`` (the propagation and any clock offset between the two hosts: what is left is
the time spent waiting in queues and for a processor, as LEDBAT, RFC 6817, separates them), and steers
its rate so that this queueing delay stays within one of its own step intervals:

    target  r* = FRESH_FRACTION / max(q, QUEUE_FLOOR_S)      q: the median queueing delay of the window
    update  r ← clip(r · clip((r*/r)^GAIN, DOWN_MAX, UP_MAX), FLOOR_HZ, cap)

once per ``CONTROL_S`` with at least ``MIN_SAMPLES`` delays (otherwise r is kept).  At a fixed point
r·q = FRESH_FRACTION = 1: a neighbour's value, published up to one of its steps before and then
queued for about one more, is about two steps old when it is used — where the estimators' delay damping
(:func:`swarmpose.runtime.estimator.stale_step_scale`) shrinks the step.  Stepping faster
would only apply more damped steps to the same old values and queue more messages; stepping slower
leaves delivered news unused.  On an idle machine q is a fraction of a millisecond and the rate stays
at the cap; as the team nears what the machine carries (or other work takes the processors) the
queues grow, q with them, and every agent backs off — all agents see the same router and the same
processors, so they settle together.  A propagation delay (a long link, ``--delay``) is not a queue
and slows nobody; its jitter is, and does.

The rule only decides *when* an agent steps, never what a step does: every step is the same law on the
latest values received (and the fixed points of the law, the equilibrium, do not depend on when its
steps are taken).

Constants (why):

* ``FRESH_FRACTION`` 1: a message waits at most one step (above);
* ``GAIN`` ½: each update moves the rate halfway (in log) to the target — a fixed target is reached
  geometrically (factor ½ per update in log) without overshoot, while the delay measured in a window
  reflects the rate of the window before;
* ``UP_MAX`` 1.25 per ``CONTROL_S`` = ½ s (×1.56 a second, from a tenth of the cap back to it in 5 s),
  ``DOWN_MAX`` ½: backing off is faster than speeding up, as in every congestion controller;
* ``FLOOR_HZ`` 1: a team's news keeps flowing even when every queue is long (the heartbeat and the
  stale-neighbour report work on seconds);
* ``QUEUE_FLOOR_S`` 1 ms: below it a delay is clock resolution and scheduling noise (r* ≤ 1000 Hz).
"""

from __future__ import annotations

import argparse
import statistics
from collections.abc import Sequence
from dataclasses import dataclass, field

from swarmpose.runtime.arguments import non_negative

AUTO = "auto"
AUTO_CAP_HZ = 100.0
FLOOR_HZ = 1.0
CONTROL_S = 0.5
MIN_SAMPLES = 5
FRESH_FRACTION = 1.0
GAIN = 0.5
UP_MAX = 1.25
DOWN_MAX = 0.5
QUEUE_FLOOR_S = 0.001
BASE_WINDOW_S = 60.0
# A window keeps at most this many delays (a fast team's second has a few thousand; the median of the
# first ones is as good).
MAX_SAMPLES = 4096


def rate_flag(text: str) -> float | str:
    """The argparse type of ``--rate``: ``auto`` (this module's rule) or a fixed rate ≥ 0 Hz."""
    if text == AUTO:
        return AUTO
    try:
        return non_negative(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected 'auto' or a number in [0, ∞), got {text}") from None


def target_rate(queue_delay_s: float) -> float:
    """The rate at which a message waits ``FRESH_FRACTION`` of a step: ``FRESH_FRACTION / q`` (q floored)."""
    return FRESH_FRACTION / max(queue_delay_s, QUEUE_FLOOR_S)


@dataclass
class RateController:
    """The ``--rate auto`` rule of one agent: the current rate, moved towards :func:`target_rate` of the
    median queueing delay of each window, within ``[floor_hz, cap_hz]``; it starts at the cap."""

    cap_hz: float = AUTO_CAP_HZ
    floor_hz: float = FLOOR_HZ
    rate_hz: float = field(init=False)
    queue_delay_s: float | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        self.floor_hz = min(self.floor_hz, self.cap_hz)
        self.rate_hz = self.cap_hz

    def update(self, queue_delays: Sequence[float]) -> float:
        """One control step with the queueing delays (s) of the window; the new rate (Hz)."""
        if len(queue_delays) < MIN_SAMPLES:
            return self.rate_hz
        self.queue_delay_s = statistics.median(queue_delays)
        factor = (target_rate(self.queue_delay_s) / self.rate_hz) ** GAIN
        rate = self.rate_hz * min(UP_MAX, max(DOWN_MAX, factor))
        self.rate_hz = min(self.cap_hz, max(self.floor_hz, rate))
        return self.rate_hz


@dataclass
class _Base:
    """The least delay of one sender over the last one to two half-windows (two buckets)."""

    current: float
    previous: float
    bucket_start: float


class QueueDelays:
    """Queueing delays of accepted messages: each delay less its sender's base delay (the least one of
    the last ``BASE_WINDOW_S``, kept in two half-window buckets).  Not thread-safe: the caller locks."""

    def __init__(self) -> None:
        self._base: dict[int, _Base] = {}
        self._window: list[float] = []

    def add(self, sender: int, delay_s: float, now: float) -> None:
        """A message from ``sender`` that took ``delay_s`` (arrival − stamp), received at ``now`` (monotonic)."""
        base = self._base.get(sender)
        if base is None:
            base = self._base[sender] = _Base(delay_s, delay_s, now)
        elif now - base.bucket_start >= BASE_WINDOW_S / 2:
            base.previous, base.current, base.bucket_start = base.current, delay_s, now
        else:
            base.current = min(base.current, delay_s)
        if len(self._window) < MAX_SAMPLES:
            self._window.append(delay_s - min(base.current, base.previous))

    def take(self) -> list[float]:
        """The window's queueing delays, and a new window."""
        window, self._window = self._window, []
        return window
