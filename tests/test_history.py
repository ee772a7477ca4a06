"""The observer's thinned convergence history: bounded, evenly spaced, first and newest kept."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from swarmpose.tools.observe.history import ThinnedHistory


@settings(max_examples=300, deadline=None)
@given(capacity=st.integers(2, 40), tail=st.integers(1, 10), n=st.integers(0, 2000))
def test_it_holds_every_stride_th_evaluation_within_its_capacity(capacity: int, tail: int, n: int) -> None:
    """After n appends of evaluation k at time k: the kept points are exactly 0, s, 2s, … < n for a
    power of two s, at most ``capacity`` and (once thinned) more than half of it; the report's points
    add the newest when the stride skips it; the tail is the last ``tail`` evaluations."""
    history = ThinnedHistory(capacity, tail)
    for k in range(n):
        history.append(float(k), -float(k))
    s = history.stride
    assert s & (s - 1) == 0
    expected = [(float(k), -float(k)) for k in range(0, n, s)]
    points = history.points()
    assert points[: len(expected)] == expected
    assert len(expected) <= capacity
    if s > 1:
        assert len(expected) > capacity // 2
    if n:
        assert points[0] == (0.0, -0.0) and points[-1] == (float(n - 1), -float(n - 1))
        assert len(points) == len(expected) + ((n - 1) % s != 0)
    assert history.recent() == [(float(k), -float(k)) for k in range(max(0, n - tail), n)]
    assert history.count == n
    assert history.last == (history.recent()[-1] if n else None)


def test_a_day_of_polls_keeps_at_most_capacity_points() -> None:
    """864 000 evaluations (a day at 10 a second) leave 1200 or fewer points, spaced 1024 apart."""
    history = ThinnedHistory(1200, 200)
    for k in range(864_000):
        history.append(k * 0.1, -3.0)
    assert history.stride == 1024
    assert len(history.points()) <= 1201
    ts = [t for t, _ in history.points()[:-1]]
    assert all(abs((b - a) - 102.4) < 1e-6 for a, b in zip(ts, ts[1:], strict=False))
