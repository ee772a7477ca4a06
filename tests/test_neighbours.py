"""How old an agent's neighbour values are, the step damping that follows, and when it republishes."""

from __future__ import annotations

import numpy as np
import pytest

from swarmpose.consensus import messages
from swarmpose.runtime.agent import HEARTBEAT_S, REPUBLISH_INTERVALS, republish_after, staleness
from swarmpose.runtime.estimator import stale_step_scale
from tests.runtime_helpers import accepted

NOW = 1.8e9  # a wall-clock time (s): the stamps and the step use the same one, so load cannot skew ages


def _held(*ages_s: float) -> dict[int, messages.State]:
    now = NOW
    return {j: accepted(messages.decode_state(messages.encode_state(j, 1, 5, np.zeros(3), np.zeros(3), now - age),
                                              j))
            for j, age in enumerate(ages_s)}


@pytest.mark.parametrize("ages, interval, expected", [
    ((0.0, 0.0), 0.01, 0.0),
    ((0.0, 0.01), 0.01, 1.0),
    ((0.02, 0.05), 0.01, 5.0),
    ((1.0, 0.2), 0.1, 10.0),
])
def test_staleness_is_the_oldest_neighbour_value_in_own_step_intervals(ages, interval, expected):
    assert staleness(_held(*ages), interval, NOW) == pytest.approx(expected, rel=1e-5)  # stamps: float64 s


def test_a_stamp_ahead_of_this_clock_counts_as_fresh():
    assert staleness(_held(-0.5, 0.0), 0.01, NOW) == 0.0


@pytest.mark.parametrize("stale, fresh, expected", [(0.0, 1.0, 1.0), (1.0, 1.0, 1.0), (4.0, 1.0, 0.25),
                                                    (2.0, 2.0, 1.0), (5.0, 2.0, 0.4)])
def test_the_step_shrinks_in_proportion_beyond_the_fresh_steps(stale, fresh, expected):
    assert stale_step_scale(stale, fresh) == pytest.approx(expected)


@pytest.mark.parametrize("interval, expected", [(0.01, REPUBLISH_INTERVALS * 0.01), (0.05, REPUBLISH_INTERVALS * 0.05),
                                                (HEARTBEAT_S / REPUBLISH_INTERVALS, HEARTBEAT_S), (1.0, HEARTBEAT_S)])
def test_an_agent_without_news_republishes_after_two_of_its_step_intervals(interval, expected):
    """After REPUBLISH_INTERVALS of its own step intervals, never later than the heartbeat."""
    assert republish_after(interval) == pytest.approx(expected)
