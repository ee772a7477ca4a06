"""The dashboard's Hz column: the observer's own measure of each agent's iteration rate, from the
iteration counters of successive status replies (closed forms on made-up counters)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from swarmpose.tools.observe.observer import RATE_WINDOW_S, ObserveOptions, Observer


def observer_with(status: dict[int, dict[str, float]]) -> Observer:
    feed = SimpleNamespace(status=status, t0=0.0)
    return Observer(feed, ObserveOptions(), lambda meas: None)  # type: ignore[arg-type, return-value]


def test_a_team_that_converges_within_a_second_has_its_rate() -> None:
    """53 iterations between two replies 0.5 s apart: 106 Hz (the agent's own figure was still 0)."""
    status: dict[int, dict[str, float]] = {0: {"k": 10, "inc": 7, "rate_hz": 0.0}}
    observer = observer_with(status)
    observer.record_iterations(100.0)
    assert observer.iteration_rate(0) is None
    status[0]["k"] = 63
    observer.record_iterations(100.5)
    assert observer.iteration_rate(0) == pytest.approx(106.0, rel=1e-12)


def test_the_rate_is_measured_over_the_recent_window_and_restarts_count_afresh() -> None:
    status: dict[int, dict[str, float]] = {1: {"k": 0, "inc": 1}}
    observer = observer_with(status)
    for step in range(21):  # 100 Hz for 5 s, then 20 Hz
        status[1]["k"] = 50 * step if step <= 10 else 500 + 10 * (step - 10)
        observer.record_iterations(0.5 * step)
    assert RATE_WINDOW_S <= 5.0  # so the window holds only 20 Hz replies
    assert observer.iteration_rate(1) == pytest.approx(20.0, rel=1e-12)
    status[1].update(k=3, inc=2)
    observer.record_iterations(11.0)
    assert observer.iteration_rate(1) is None
    status[1]["k"] = 13
    observer.record_iterations(11.5)
    assert observer.iteration_rate(1) == pytest.approx(20.0, rel=1e-12)
