"""``--rate auto``: the rate rule, the queueing delays it is fed, and the flag (no processes)."""

from __future__ import annotations

import argparse
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarmpose.runtime import pacing
from swarmpose.runtime.pacing import QueueDelays, RateController, rate_flag, target_rate


def test_target_rate_makes_the_queueing_delay_one_step():
    assert target_rate(0.02) == pytest.approx(pacing.FRESH_FRACTION / 0.02)
    assert target_rate(0.0) == target_rate(-0.003) == pacing.FRESH_FRACTION / pacing.QUEUE_FLOOR_S


def test_a_steady_delay_is_approached_halfway_in_log_each_update():
    """Closed form: with a constant delay q the log-distance to r* = 1/q halves per update
    (GAIN ½) as long as no step is clipped, so r_n = r* (r_0/r*)^(½ⁿ)."""
    controller = RateController(cap_hz=100.0)
    q = 0.016  # r* = 62.5 Hz: the first factor (0.625)^½ ≈ 0.79 is inside [DOWN_MAX, UP_MAX]
    star = pacing.FRESH_FRACTION / q
    for n in range(1, 12):
        rate = controller.update([q] * pacing.MIN_SAMPLES)
        assert rate == pytest.approx(star * (100.0 / star) ** (0.5**n), rel=1e-12)
    assert controller.queue_delay_s == q


def test_each_update_is_clipped_and_the_rate_stays_between_floor_and_cap():
    controller = RateController(cap_hz=100.0)
    assert controller.update([1.0] * 9) == 50.0  # r* = 1 Hz: at most halved per update
    assert controller.update([1.0] * 9) == 25.0
    for _ in range(20):
        controller.update([10.0] * 9)  # r* = 0.1 Hz, below the floor
    assert controller.rate_hz == pacing.FLOOR_HZ
    assert controller.update([0.0] * 9) == pacing.FLOOR_HZ * pacing.UP_MAX  # speeding up: at most ×1.25
    for _ in range(40):
        controller.update([0.0] * 9)
    assert controller.rate_hz == 100.0  # never above the cap


def test_too_few_delays_keep_the_rate():
    controller = RateController(cap_hz=40.0)
    controller.update([1.0] * pacing.MIN_SAMPLES)
    assert controller.update([1.0] * (pacing.MIN_SAMPLES - 1)) == 20.0
    assert controller.update([]) == 20.0


def test_the_median_ignores_a_minority_of_late_messages():
    controller = RateController(cap_hz=100.0)
    controller.update([0.001] * 6 + [5.0] * 5)  # median 1 ms: r* = 1000 Hz, capped
    assert controller.rate_hz == 100.0


def test_a_cap_below_the_floor_is_the_rate():
    assert RateController(cap_hz=0.5).update([10.0] * 9) == 0.5


def test_queueing_delay_is_the_delay_less_the_senders_least_one():
    """A sender's constant offset (propagation, clock offset between hosts) is no queue; what
    exceeds the least delay seen from that sender is."""
    delays = QueueDelays()
    for k, d in enumerate([0.30, 0.25, 0.27, 0.31]):  # sender 1: a clock 0.25 s behind
        delays.add(1, d, now=float(k))
    delays.add(2, -0.10, now=4.0)  # sender 2: a clock ahead (negative raw delays)
    delays.add(2, -0.08, now=5.0)
    # each delay less the least seen so far from its sender
    assert delays.take() == pytest.approx([0.0, 0.0, 0.02, 0.06, 0.0, 0.02])
    assert delays.take() == []


def test_the_base_delay_forgets_after_one_to_two_half_windows():
    """A route that got slower for good (a new base) stops counting as queue within BASE_WINDOW_S."""
    delays = QueueDelays()
    half = pacing.BASE_WINDOW_S / 2
    delays.add(1, 0.001, now=0.0)
    delays.add(1, 0.050, now=half + 1)  # new bucket: the old minimum is still remembered
    delays.add(1, 0.050, now=2 * half + 2)  # the bucket with 1 ms has rotated out
    delays.add(1, 0.050, now=2 * half + 3)
    assert delays.take() == pytest.approx([0.0, 0.049, 0.0, 0.0])


def test_a_window_holds_at_most_max_samples():
    delays = QueueDelays()
    for k in range(pacing.MAX_SAMPLES + 10):
        delays.add(k % 3, 0.01, now=0.0)
    assert len(delays.take()) == pacing.MAX_SAMPLES


@given(st.lists(st.floats(-1e3, 1e3), min_size=pacing.MIN_SAMPLES, max_size=50),
       st.floats(0.1, 1000.0))
def test_any_window_gives_a_rate_between_floor_and_cap(window, cap):
    controller = RateController(cap_hz=cap)
    rate = controller.update(window)
    assert min(pacing.FLOOR_HZ, cap) <= rate <= cap and math.isfinite(rate)


def test_the_rate_flag_is_auto_or_a_non_negative_number():
    assert rate_flag("auto") == "auto"
    assert rate_flag("12.5") == 12.5 and rate_flag("0") == 0.0
    for bad in ("-5", "fast", "nan", "inf"):
        with pytest.raises(argparse.ArgumentTypeError, match="expected 'auto' or a number in"):
            rate_flag(bad)
