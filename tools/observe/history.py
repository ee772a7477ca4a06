"""The observer's convergence history, in memory that does not grow with the length of a run.

An observer evaluates the team's distance once a poll (10 a second by default) for as long as it
watches — minutes in a test, days in a deployment — so a list of every evaluation grows without
bound.  :class:`ThinnedHistory` holds every evaluation until it has ``capacity`` of them, then drops
every second one and from then on keeps one evaluation in two, then in four, …: what it holds is
always every ``stride``-th evaluation (0, s, 2s, …), evenly spaced over the whole run, between
``capacity / 2`` and ``capacity`` of them.  The newest evaluations are also held, unthinned, for the
dashboard's sparkline.
"""

from __future__ import annotations

import collections

Point = tuple[float, float]  # (elapsed s, log10 distance)


class ThinnedHistory:
    """Every ``stride``-th evaluation of a run (at most ``capacity``) and the last ``tail`` ones."""

    def __init__(self, capacity: int, tail: int) -> None:
        if capacity < 2:
            raise ValueError(f"capacity {capacity}: expected at least 2")
        self.capacity = capacity
        self.count = 0  # evaluations appended over the run
        self.stride = 1
        self._kept: list[Point] = []
        self._tail: collections.deque[Point] = collections.deque(maxlen=tail)

    def append(self, t: float, log10_distance: float) -> None:
        point = (t, log10_distance)
        self._tail.append(point)
        if self.count % self.stride == 0:
            self._kept.append(point)
            if len(self._kept) > self.capacity:
                self._kept = self._kept[::2]
                self.stride *= 2
        self.count += 1

    @property
    def last(self) -> Point | None:
        """The newest evaluation, if any."""
        return self._tail[-1] if self._tail else None

    def points(self) -> list[Point]:
        """The kept evaluations, the first and the newest always among them."""
        last = self.last
        if last is None or (self.count - 1) % self.stride == 0:
            return list(self._kept)
        return [*self._kept, last]

    def recent(self) -> list[Point]:
        """The last ``tail`` evaluations, unthinned."""
        return list(self._tail)
