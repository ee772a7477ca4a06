"""The step damping an agent applies when its neighbours' values are old."""

from __future__ import annotations

import numpy as np
import pytest

from swarmpose.consensus import messages
from swarmpose.runtime.agent import FRESH_INTERVALS, HEARTBEAT_S, delay_damping, republish_after
from tests.runtime_helpers import accepted

NOW = 1.8e9  # a wall-clock time (s): the stamps and the step use the same one, so load cannot skew ages


def _held(*ages_s: float) -> dict[int, messages.State]:
    now = NOW
    return {j: accepted(messages.decode_state(messages.encode_state(j, 1, 5, np.zeros(3), np.zeros(3), now - age),
                                              j))
            for j, age in enumerate(ages_s)}


@pytest.mark.parametrize("ages, interval, expected", [
    ((0.0, 0.0), 0.01, 1.0),
    ((0.0, 0.5 * FRESH_INTERVALS * 0.01), 0.01, 1.0),
    ((0.0, 0.05), 0.01, FRESH_INTERVALS * 0.01 / 0.05),
    ((1.0, 0.2), 0.1, FRESH_INTERVALS * 0.1 / 1.0),
])
def test_the_step_is_scaled_by_the_oldest_neighbour_value_beyond_a_few_own_intervals(ages, interval, expected):
    """1 while every value is at most FRESH_INTERVALS of the agent's own step intervals old, then
    FRESH_INTERVALS·interval / age of the oldest (the 50 ± 10 ms delay test depends on it)."""
    assert delay_damping(_held(*ages), interval, NOW) == pytest.approx(expected, rel=1e-5)  # stamps: float64 s


@pytest.mark.parametrize("interval, expected", [(0.01, FRESH_INTERVALS * 0.01), (0.05, FRESH_INTERVALS * 0.05),
                                                (HEARTBEAT_S / FRESH_INTERVALS, HEARTBEAT_S), (1.0, HEARTBEAT_S)])
def test_an_agent_without_news_republishes_once_a_value_of_its_would_be_stale(interval, expected):
    """After FRESH_INTERVALS of its own step intervals (the age at which the damping calls a value old),
    never later than the heartbeat."""
    assert republish_after(interval) == pytest.approx(expected)
