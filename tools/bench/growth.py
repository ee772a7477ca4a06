"""Does a series grow beyond its noise?  The rule ``bench soak`` applies to every process's RSS,
open file descriptors and threads.

* slope b: Theil–Sen, the median of the slopes (yⱼ − yᵢ)/(tⱼ − tᵢ) over every pair tᵢ < tⱼ (Sen 1968,
  J. Amer. Statist. Assoc. 63, eq. 2.3), with intercept a = median(yᵢ − b·tᵢ): robust to a minority of
  outlying samples (a garbage collection, a burst of messages), unlike least squares;
* noise σ̂ = 1.4826 · median |rᵢ − median r| of the residuals rᵢ = yᵢ − (a + b·tᵢ) (the MAD, scaled to
  estimate σ of Gaussian noise);
* growth G = b · (t_last − t_first), what the trend added over the series;
* the series **grows beyond noise** iff G > max(k·σ̂, floor), k = :data:`NOISE_K`; ``floor`` is the
  smallest growth that counts for the quantity (:data:`FLOORS`), so an exactly flat series (σ̂ = 0)
  is not flagged by one extra page, descriptor or thread.

For flat noise the Theil–Sen slope scatters by about σ·√(12/n)/span, so G ≈ 0.14σ for n = 600 samples
and ≈ 1.1σ for n = 10: k = 3 leaves a flat series flagged rarely even at the fewest samples fitted.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

NOISE_K = 3.0
MAD_TO_SIGMA = 1.4826
# The smallest growth over a series that counts, per quantity sampled.
FLOORS = {"rss_kib": 1024.0, "anon_kib": 1024.0, "fds": 1.0, "threads": 1.0}
# Longer series are thinned evenly to this many points (the pairs grow as n²).
MAX_POINTS = 1000
RULE = (f"growth = Theil–Sen slope × span of the fitted samples; grows beyond noise iff growth > "
        f"max({NOISE_K:g} × 1.4826 × MAD of the residuals, floor)")


@dataclass(frozen=True)
class Growth:
    """The fit of one series and its verdict (slope per minute; growth, noise and threshold in the
    series' unit)."""

    samples: int
    span_s: float
    slope_per_min: float
    growth: float
    noise: float
    threshold: float
    grows: bool

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def theil_sen(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(slope, intercept) of the Theil–Sen line through ``(t, y)`` (at least two distinct ``t``)."""
    i, j = np.triu_indices(len(t), 1)
    dt = t[j] - t[i]
    keep = dt > 0
    slope = float(np.median((y[j] - y[i])[keep] / dt[keep]))
    return slope, float(np.median(y - slope * t))


def assess(t: np.ndarray, y: np.ndarray, floor: float, k: float = NOISE_K) -> Growth:
    """Apply the rule of this module to the series ``y`` sampled at times ``t`` (seconds, increasing)."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    samples = len(t)
    if samples > MAX_POINTS:
        pick = np.linspace(0, len(t) - 1, MAX_POINTS).round().astype(int)
        t, y = t[pick], y[pick]
    slope, intercept = theil_sen(t, y)
    residuals = y - (intercept + slope * t)
    noise = k * MAD_TO_SIGMA * float(np.median(np.abs(residuals - np.median(residuals))))
    span = float(t[-1] - t[0])
    growth = slope * span
    threshold = max(noise, floor)
    return Growth(samples=samples, span_s=span, slope_per_min=slope * 60.0, growth=growth, noise=noise,
                  threshold=threshold, grows=growth > threshold)
