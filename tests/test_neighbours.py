"""How stale an agent's neighbour values are, and the step damping that follows from it."""

from __future__ import annotations

import time

import numpy as np
import pytest

from node import wire
from node.agent import FRESH_INTERVALS, delay_damping
from node.neighbours import NeighbourTable


def _state(sender: int, k: int, stamp: float) -> bytes:
    return wire.encode_state(sender, 1, k, np.zeros(3), np.zeros(3), stamp)


def test_lag_is_the_transport_delay_of_the_held_values_not_their_age():
    """A value sent 0.3 s before it arrived has lag 0.3 s however long it is held; a neighbour
    that sent its value promptly 'long ago' (a slow neighbour that has not stepped since) adds
    no lag; the table reports the largest lag among its neighbours."""
    table = NeighbourTable([1, 2], wire.decode_state)
    assert table.lag() == 0.0
    assert table.offer(1, _state(1, 5, time.time()))
    time.sleep(0.2)  # neighbour 1's value ages while held, but nothing newer was in flight
    assert table.lag() < 0.05
    assert table.offer(2, _state(2, 3, time.time() - 0.3))  # this one spent 0.3 s in transit
    assert table.lag() == pytest.approx(0.3, abs=0.05)
    assert table.offer(2, _state(2, 4, time.time()))  # its next message came straight through
    assert table.lag() < 0.05


def test_rejected_messages_leave_the_lag_alone():
    table = NeighbourTable([1], wire.decode_state)
    assert table.offer(1, _state(1, 5, time.time()))
    assert not table.offer(1, _state(1, 4, time.time() - 10.0))  # a replayed older iteration
    assert not table.offer(1, b"\x00garbage")
    assert table.lag() < 0.05


@pytest.mark.parametrize("lag, interval, expected", [
    (0.0, 0.01, 1.0),
    (FRESH_INTERVALS * 0.01, 0.01, 1.0),
    (0.05, 0.01, FRESH_INTERVALS * 0.01 / 0.05),
    (1.0, 0.1, FRESH_INTERVALS * 0.1 / 1.0),
])
def test_the_step_is_scaled_down_only_beyond_a_few_own_intervals_of_lag(lag, interval, expected):
    assert delay_damping(lag, interval) == pytest.approx(expected, rel=1e-12)
