"""The soak's growth rule on synthetic series: Theil–Sen against SciPy's, flat noise is no growth, a
linear leak is, outliers and a flat integer series do not fool it; and the per-process footprint."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from swarmpose.tools.bench.footprint import GROWTH, NO_GROWTH, NOT_FITTED, footprint
from swarmpose.tools.bench.growth import FLOORS, MAX_POINTS, assess, theil_sen
from swarmpose.tools.bench.sampling import Incarnation


@settings(max_examples=50, deadline=None)
@given(n=st.integers(2, 80), seed=st.integers(0, 10**6))
def test_theil_sen_slope_is_scipys(n, seed):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 100, n))
    y = 3.0 * t + rng.normal(0, 5, n)
    slope, intercept = theil_sen(t, y)
    assert slope == pytest.approx(stats.theilslopes(y, t).slope, rel=1e-12, abs=1e-12)
    assert intercept == pytest.approx(np.median(y - slope * t))


def test_flat_noise_is_no_growth():
    rng = np.random.default_rng(1)
    t = np.arange(600.0)
    flagged = 0
    for _ in range(200):
        y = 50_000 + rng.normal(0, 300, t.size)  # RSS in KiB, σ = 300 KiB
        g = assess(t, y, FLOORS["rss_kib"])
        flagged += g.grows
        assert abs(g.slope_per_min) < 60  # the fitted trend is tiny against σ
    assert flagged == 0


def test_a_linear_leak_is_growth_and_its_rate_is_measured():
    rng = np.random.default_rng(2)
    t = np.arange(600.0)
    leak_per_min = 400.0  # KiB/min: 4 MiB over ten minutes, with σ = 300 KiB of noise
    y = 50_000 + leak_per_min / 60 * t + rng.normal(0, 300, t.size)
    g = assess(t, y, FLOORS["rss_kib"])
    assert g.grows and g.slope_per_min == pytest.approx(leak_per_min, rel=0.05)
    assert g.growth == pytest.approx(g.slope_per_min / 60 * 599)
    assert g.noise == pytest.approx(3 * 300, rel=0.15)  # 3 σ̂, σ̂ from the MAD


def test_a_leak_below_the_floor_or_the_noise_is_not_growth():
    t = np.arange(300.0)
    assert not assess(t, 100 + t / 300 * 0.9, FLOORS["fds"]).grows  # 0.9 descriptors over the series
    assert assess(t, 100 + t / 300 * 3, FLOORS["fds"]).grows
    rng = np.random.default_rng(3)
    noisy = 50_000 + 2 / 60 * t + rng.normal(0, 400, t.size)  # 10 KiB in all against σ = 400
    assert not assess(t, noisy, FLOORS["rss_kib"]).grows


def test_outliers_and_integer_plateaus_do_not_fool_it():
    t = np.arange(400.0)
    y = np.full(t.size, 24.0)  # threads: flat with a few spikes
    y[::37] = 40
    g = assess(t, y, FLOORS["threads"])
    assert g.slope_per_min == 0 and not g.grows
    fds = np.where(t < 200, 30.0, 31.0)  # one descriptor more halfway: within the floor
    assert not assess(t, fds, FLOORS["fds"]).grows


def test_long_series_are_thinned_and_keep_their_slope():
    t = np.arange(5000.0)
    y = 2.0 * t
    g = assess(t, y, 1.0)
    assert g.samples == 5000 and g.slope_per_min == pytest.approx(120.0) and g.span_s == 4999
    assert MAX_POINTS < 5000


def _inc(name: str, pid: int, t: np.ndarray, anon: np.ndarray, file_kib: np.ndarray | float = 20_000.0) -> Incarnation:
    """A process whose resident set is ``anon`` plus ``file_kib`` of file pages."""
    return Incarnation(name, pid, t, {"rss_kib": anon + file_kib, "anon_kib": anon, "fds": np.full(t.size, 20.0),
                                      "threads": np.full(t.size, 12.0)})


def test_footprint_fits_each_process_after_its_warm_up_and_judges_each_kind():
    t = np.arange(0.0, 300.0)
    leak = 50_000 + 10 * t  # 600 KiB/min
    flat = np.full(t.size, 40_000.0)
    restarted = np.arange(250.0, 300.0)  # 50 samples, 20 of them after its own 30 s warm-up
    short = np.arange(290.0, 300.0)
    doc = footprint([_inc("observer", 1, t, leak), _inc("agent-0", 2, t, flat),
                     _inc("agent-1", 3, restarted, np.full(restarted.size, 41_000.0)),
                     _inc("agent-1", 4, short, np.full(short.size, 41_000.0)),
                     _inc("router", 5, short, np.full(short.size, 30_000.0))], faults_start_s=40.0, warmup_s=30.0)
    rows = {r["pid"]: r for r in doc["processes"]}
    assert rows[1]["fitted"] and rows[1]["anon_kib"]["fit"]["samples"] == 260  # t = 40 … 299
    assert rows[1]["anon_kib"]["fit"]["slope_per_min"] == pytest.approx(600.0)
    assert rows[3]["fitted"] and rows[3]["anon_kib"]["fit"]["samples"] == 20
    assert not rows[4]["fitted"] and not rows[5]["fitted"]
    kinds = doc["kinds"]
    assert kinds["observer"]["verdict"] == GROWTH and kinds["observer"]["anon_kib"]["grows"] == ["observer (pid 1)"]
    assert kinds["agent"]["verdict"] == NO_GROWTH and kinds["agent"]["processes"] == 3
    assert kinds["agent"]["fitted"] == 2 and kinds["agent"]["anon_kib"]["max"] == 41_000
    assert kinds["router"]["verdict"] == NOT_FITTED and kinds["router"]["anon_kib"]["first"] == 30_000
    assert not doc["no_growth"]


def test_file_pages_read_in_are_fitted_but_not_judged():
    """File pages climbing at 600 KiB/min (a library's code read in as it runs; anonymous memory flat)
    show in the resident set's fit, but are no growth; the same climb in anonymous memory is."""
    t = np.arange(0.0, 300.0)
    climb = 10.0 * t
    code = footprint([_inc("agent-0", 1, t, np.full(t.size, 20_000.0), 20_000.0 + climb)], 40.0, 30.0)
    assert code["processes"][0]["rss_kib"]["fit"]["grows"] and not code["processes"][0]["anon_kib"]["fit"]["grows"]
    assert code["kinds"]["agent"]["rss_kib"]["judged"] is False and code["kinds"]["agent"]["anon_kib"]["judged"]
    assert code["kinds"]["agent"]["verdict"] == NO_GROWTH and code["no_growth"]
    heap = footprint([_inc("agent-0", 1, t, 20_000.0 + climb)], 40.0, 30.0)
    assert heap["kinds"]["agent"]["verdict"] == GROWTH
