"""Dropping wrong edges before the consensus law starts: the pairwise-disagreement test (docs/robust-consensus.md).

Both directions of an edge are measured (the scenario schema requires it), and after the start-up
exchange both agents of edge (a, b), a < b, hold the same four raw values ``t̃_ab, R̃_ab, t̃_ba, R̃_ba``.
For correct measurements the corrected Definition 3 holds up to noise: ``R̃_ab R̃_ba ≈ I`` and
``t̃_ab + R̃_ab t̃_ba ≈ 0`` — the two sides that (19) and (20) average.  The disagreement

    e = (e_t, e_R),   e_t = t̃_ab + R̃_ab t̃_ba,   e_R = log(R̃_ab R̃_ba)^∨

is, under the generators' noise model (``t̃ = t + N(0, σ_t² I)``, ``R̃ = R exp(ε^)``, ``ε ~ N(0, σ_r² I)``,
each direction independent), to first order ``e_t = n_ab + R_ab n_ba + B ε_ab``,
``e_R = C ε_ab + ε_ba`` with ``B = −R_ab [t_ba]ₓ``, ``C = R_ab`` (3-D; in 2-D ``B = R_ab J t_ba``,
``C = 1``), so zero-mean Gaussian with covariance

    Σ = [[2σ_t² I + σ_r² B Bᵀ,  σ_r² B Cᵀ], [σ_r² C Bᵀ,  2σ_r² I]]

(``B``, ``C`` evaluated at the measured values) and ``s = eᵀ Σ⁻¹ e`` is χ² with d + r degrees of
freedom (3 in 2-D, 6 in 3-D).  An edge with ``s`` above the threshold (default the 0.9999 quantile,
:data:`CONFIDENCE`) is dropped by both agents.

**Why both agents drop the same edge**: each computes ``s`` by :func:`statistic` from the same four
float64 values (msgpack carries them bit for bit) in the same order (lower id's measurement first),
one edge at a time, so both get the same float and the same decision; no message is needed.

**Why the law stays well posed**: the kept edges keep their pairwise processing (19)/(20)/(21), whose
offsets cancel pair by pair, so the kept offsets are minimally consistent (Definition 2) whatever was
dropped.  Theorem 3 also needs the kept graph connected; an agent cannot see that (it would need every
other edge's decision), so the simulator and the observer check it and name the components.

This module is plain numpy and math: an agent process imports it (no scipy; the χ² quantile is
:func:`chi2_quantile`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarmpose.consensus.options import ROBUST_RULES
from swarmpose.errors import SwarmposeError
from swarmpose.geometry import rotation, so3

# The χ² probability of the default threshold: a right edge is dropped with probability 1e-4, where
# the centralized GNC's 0.99 drops one in a hundred of them for no gain in recall (the wrong edges
# score far above either quantile: docs/robust-consensus.md, "Precision and recall").
CONFIDENCE = 0.9999


def chi2_cdf(x: float, dof: int) -> float:
    """``P(dof/2, x/2)``, the regularised lower incomplete gamma by its power series (x ≥ 0)."""
    if x <= 0.0:
        return 0.0
    s, z = 0.5 * dof, 0.5 * x
    term = 1.0 / s
    total = term
    n = 1
    while term > 1e-17 * total:
        term *= z / (s + n)
        total += term
        n += 1
    return min(1.0, math.exp(s * math.log(z) - z - math.lgamma(s)) * total)


def chi2_quantile(p: float, dof: int) -> float:
    """The χ² quantile of probability ``p`` (bisection on :func:`chi2_cdf`; no scipy in an agent)."""
    if not 0.0 < p < 1.0 or dof < 1:
        raise SwarmposeError(f"a χ² quantile needs 0 < p < 1 and dof ≥ 1, got p = {p}, dof = {dof}")
    lo, hi = 0.0, float(dof)
    while chi2_cdf(hi, dof) < p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if chi2_cdf(mid, dof) < p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def default_threshold(dimension: int) -> float:
    """``χ²⁻¹(0.9999; d + r)``: 21.11 in 2-D, 27.86 in 3-D."""
    return chi2_quantile(CONFIDENCE, dimension + rotation.rotation_dim(dimension))


def disagreement(t_ab: np.ndarray, R_ab: np.ndarray, t_ba: np.ndarray, R_ba: np.ndarray) -> np.ndarray:
    """``e = (t̃_ab + R̃_ab t̃_ba, log(R̃_ab R̃_ba)^∨)`` of one edge: ``(d + r,)``."""
    e_t = t_ab + R_ab @ t_ba
    e_R = rotation.log(R_ab @ R_ba)
    return np.concatenate([e_t, e_R])


def covariance(R_ab: np.ndarray, t_ba: np.ndarray, sigma_t: float, sigma_r: float) -> np.ndarray:
    """Σ of :func:`disagreement` to first order (module docstring)."""
    d = t_ba.shape[0]
    if d == 3:
        B = -R_ab @ so3.hat(t_ba)
        C = R_ab
    else:
        B = (R_ab @ np.array([-t_ba[1], t_ba[0]])).reshape(2, 1)
        C = np.ones((1, 1))
    r = C.shape[0]
    top = np.hstack([2.0 * sigma_t**2 * np.eye(d) + sigma_r**2 * B @ B.T, sigma_r**2 * B @ C.T])
    bottom = np.hstack([sigma_r**2 * C @ B.T, 2.0 * sigma_r**2 * np.eye(r)])
    return np.vstack([top, bottom])


@dataclass(frozen=True)
class PairwiseTest:
    """The edge test: noise standard deviations (m, rad) and the χ² threshold of ``s``."""

    sigma_t: float
    sigma_r: float
    threshold: float

    def __post_init__(self) -> None:
        for name in ("sigma_t", "sigma_r", "threshold"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise SwarmposeError(f"the pairwise test's {name} must be positive and finite, got {value}")

    def statistic(self, t_ab: np.ndarray, R_ab: np.ndarray, t_ba: np.ndarray, R_ba: np.ndarray) -> float:
        """``s = eᵀΣ⁻¹e`` of edge (a, b), the lower id's measurement ``(t_ab, R_ab)`` first."""
        e = disagreement(t_ab, R_ab, t_ba, R_ba)
        S = covariance(R_ab, t_ba, self.sigma_t, self.sigma_r)
        return float(e @ np.linalg.solve(S, e))

    def statistics(self, agent: int, neighbours: np.ndarray, t_mine: np.ndarray, R_mine: np.ndarray,
                   t_theirs: np.ndarray, R_theirs: np.ndarray) -> np.ndarray:
        """``s`` of each of ``agent``'s edges, one edge at a time in the canonical order (module docstring)."""
        out = np.empty(len(neighbours))
        for k, j in enumerate(neighbours.tolist()):
            if agent < j:
                out[k] = self.statistic(t_mine[k], R_mine[k], t_theirs[k], R_theirs[k])
            else:
                out[k] = self.statistic(t_theirs[k], R_theirs[k], t_mine[k], R_mine[k])
        return out

    def wrong(self, agent: int, neighbours: np.ndarray, t_mine: np.ndarray, R_mine: np.ndarray,
              t_theirs: np.ndarray, R_theirs: np.ndarray) -> np.ndarray:
        """Bool per neighbour: the edge fails the test (``s`` above the threshold, or not finite)."""
        s = self.statistics(agent, neighbours, t_mine, R_mine, t_theirs, R_theirs)
        return ~(s <= self.threshold)


def from_noise(noise: Mapping[str, Any], dimension: int, threshold: float | None = None,
               sigma_t: float | None = None, sigma_r_deg: float | None = None) -> PairwiseTest:
    """The test of a scenario's ``noise`` block (``t_std_m``, ``r_std_deg``) unless given explicitly."""
    st = noise.get("t_std_m") if sigma_t is None else sigma_t
    sr = noise.get("r_std_deg") if sigma_r_deg is None else sigma_r_deg
    if st is None or sr is None:
        raise SwarmposeError("--robust pairwise needs the noise model: the scenario has no noise "
                             "{t_std_m, r_std_deg}; give --noise-t and --noise-r-deg")
    c2 = default_threshold(dimension) if threshold is None else threshold
    return PairwiseTest(float(st), math.radians(float(sr)), float(c2))


def robust_test(rule: str, noise: Mapping[str, Any], dimension: int, threshold: float | None = None,
                sigma_t: float | None = None, sigma_r_deg: float | None = None) -> PairwiseTest | None:
    """The test of ``--robust RULE`` (None for ``none``; its other flags then are an error)."""
    if rule not in ROBUST_RULES:
        raise SwarmposeError(f"unknown --robust {rule!r}; expected one of {', '.join(ROBUST_RULES)}")
    if rule == "none":
        if any(v is not None for v in (threshold, sigma_t, sigma_r_deg)):
            raise SwarmposeError("--threshold, --noise-t and --noise-r go with --robust pairwise")
        return None
    return from_noise(noise, dimension, threshold, sigma_t, sigma_r_deg)
