"""Graduated non-convexity around RS+PS: robust PGO that names the measurements it rejects.

Yang, Antonante, Tzoumas, Carlone, *Graduated Non-Convexity for Robust Spatial Perception* (RA-L
2020; "GNC" below): the robust problem ``min Σ_k ρ(r_k)`` is solved as a sequence of weighted
least-squares problems ``min Σ_k w_k r_k²`` — here the weighted RS+PS pipeline, each measurement's
κ_k, τ_k (or information matrix) scaled by w_k — alternating with the closed-form weight update of
the surrogate ρ_μ while the control parameter μ moves from a convex surrogate to ρ itself.

``r_k²`` is the measurement's term of the objective minimised (f's ``κ‖R_j − R_iR̃‖²_F +
τ‖t_j − t_i − R_it̃‖²``, or F's ``e_kᵀI_ke_k`` with ``--information full``).  Under the noise model
for which f is twice the negative log-likelihood (τ = 1/σ_t², κ = 1/(2σ_R²), docs/solvers.md) it is
χ²-distributed with d + r degrees of freedom (3 in 2-D, 6 in 3-D), so the default threshold is the
quantile ``c̄² = χ²⁻¹(0.99; d + r)`` (11.34 in 2-D, 16.81 in 3-D): an inlier is rejected with
probability 1 %.  Losses and weight updates (GNC, §IV, Examples 2 and 4):

* TLS ``ρ(r) = min(r², c̄²)``: ``w = 1`` if ``r² ≤ μ/(μ+1)·c̄²``, ``0`` if ``r² ≥ (μ+1)/μ·c̄²``, else
  ``c̄/r·√(μ(μ+1)) − μ``; ``μ₀ = c̄²/(2r²_max − c̄²)``, ``μ ← 1.4μ``; stops when every weight is
  0 or 1 and unchanged by the last update.  Rejected: ``w < ½`` (at the end, ``w = 0``).
* Geman–McClure ``ρ(r) = c̄²r²/(c̄² + r²)``: ``w = (μc̄²/(r² + μc̄²))²``; ``μ₀ = 2r²_max/c̄²``,
  ``μ ← max(1, μ/1.4)``; stops at ``μ = 1`` once no weight changes by more than 1e-4.  Rejected:
  ``w < ¼``, i.e. ``r² > c̄²``.

Both stop after :data:`MAX_OUTER` weight updates at the latest.  The first estimate is the plain
RS+PS solution; when no residual exceeds c̄² there is nothing to reject and that solution is the
result, bit for bit.  Each later weighted problem starts from the previous estimate (RS, positions
(13), PS).  Trusted measurements (``trust_odometry``: consecutive vertex ids) keep weight 1 and do
not enter r²_max.  A weight enters the solver as at least :data:`WEIGHT_FLOOR` so that a pose whose
every measurement is rejected stays determined (it contributes ≤ 1e-10 of its residual).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.geometry.rotation import rotation_dim
from swarmpose.pgo.chordal import positions
from swarmpose.pgo.cost import FULL, ISOTROPIC, full_residuals, measurement_frames, translation_residuals
from swarmpose.pgo.laplacian import LaplacianSystem
from swarmpose.pgo.linearise import LEVER_ESTIMATE
from swarmpose.pgo.pattern import PosePattern
from swarmpose.pgo.pipeline import Anchor, Solution, anchor_of, solve
from swarmpose.pgo.ps import COST_THRESHOLD, pose_synchronisation
from swarmpose.pgo.rs import DELTA_THRESHOLD, MAX_ITERATIONS, rotation_synchronisation
from swarmpose.problem.graph import PoseGraph

GNC_TLS, GNC_GM = "gnc-tls", "gnc-gm"
LOSSES = (GNC_TLS, GNC_GM)
# The χ² probability of the default threshold.
CONFIDENCE = 0.99
# GNC's factor of μ per weight update (GNC §V; GTSAM's GncParams default).
MU_STEP = 1.4
# Weight updates at most (GTSAM's GncParams default).
MAX_OUTER = 100
# Geman–McClure: the largest weight change of a converged run.
WEIGHT_TOL = 1e-4
WEIGHT_FLOOR = 1e-10
# RS and PS steps of each weighted solve between two weight updates (the final solve: to convergence).
INNER_ITERATIONS = 3
# Rounds of the final TLS descent at most, and the re-admission ladder (multiples of c̄²).
MAX_DESCENT = 10
READMIT_FACTORS = (2.0, 4.0, 8.0, 16.0, 32.0, 64.0)
# Weights below these are rejections: TLS ½ (its weights end at 0 or 1), GM ¼ (r² > c̄²).
REJECT_BELOW = {GNC_TLS: 0.5, GNC_GM: 0.25}


@dataclass(frozen=True)
class RobustOptions:
    """The robust loss, its threshold c̄² (``None``: the χ² quantile of the module docstring at
    ``confidence``), and whether odometry (consecutive vertex ids) is trusted."""

    loss: str = GNC_TLS
    threshold: float | None = None
    confidence: float = CONFIDENCE
    trust_odometry: bool = False


@dataclass(frozen=True)
class RobustSolution:
    """The final estimate (its costs are of the weighted objective), every measurement's final
    weight, the rejected measurements' indices, c̄², the weight updates made and the final μ."""

    solution: Solution
    weights: np.ndarray
    rejected: np.ndarray
    threshold: float
    loss: str
    updates: int
    mu: float
    converged: bool


def default_threshold(dimension: int, confidence: float = CONFIDENCE) -> float:
    """``c̄² = χ²⁻¹(confidence; d + r)``: 11.34 (2-D) or 16.81 (3-D) at 0.99."""
    return chi2_quantile(confidence, dimension + rotation_dim(dimension))


def chi2_tails(x: float, k: int) -> tuple[float, float]:
    """``(P, Q)``: the χ² distribution function of ``k`` degrees of freedom at ``x`` and its
    complement, the regularised incomplete gammas ``P(a, y)``, ``Q(a, y)`` at ``a = k/2``,
    ``y = x/2``, each from a sum of positive terms (no cancellation, so either tail is accurate):
    below ``y = a + 1`` the series ``P = y^a e^{−y} Σ_n y^n / Γ(a + n + 1)``, above it the finite
    sum ``Q = Q(s₀, y) + Σ_{s₀ ≤ s < a} y^s e^{−y} / Γ(s + 1)`` from ``Q(½, y) = erfc √y`` or
    ``Q(1, y) = e^{−y}`` (k integer).  Closed forms rather than scipy.stats, whose import costs
    more than a small robust solve."""
    a, y = 0.5 * k, 0.5 * x
    if y <= 0.0:
        return 0.0, 1.0
    if y < a + 1.0:
        term = math.exp(a * math.log(y) - y - math.lgamma(a + 1.0))
        total, n = term, 1.0
        while term > 1e-17 * total:
            term *= y / (a + n)
            total += term
            n += 1.0
        return total, 1.0 - total
    s, q = (0.5, math.erfc(math.sqrt(y))) if k % 2 else (1.0, math.exp(-y))
    while s < a:
        q += math.exp(s * math.log(y) - y - math.lgamma(s + 1.0))
        s += 1.0
    return 1.0 - q, q


def chi2_quantile(p: float, k: int) -> float:
    """``x`` with ``P(χ²_k ≤ x) = p``, by bisection on the more accurate tail of :func:`chi2_tails`."""

    def below(x: float) -> bool:
        lower, upper = chi2_tails(x, k)
        return lower < p if p <= 0.5 else upper > 1.0 - p

    lo, hi = 0.0, float(k)
    while below(hi):
        lo, hi = hi, 2.0 * hi
    while hi - lo > 1e-14 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if below(mid) else (lo, mid)
    return 0.5 * (lo + hi)


def residuals(graph: PoseGraph, t: np.ndarray, R: np.ndarray, information: str = ISOTROPIC) -> np.ndarray:
    """``r_k²``: each measurement's term of the objective (f, or F with ``information == "full"``)."""
    if information == FULL:
        assert graph.information is not None  # checked by the pipeline
        e = full_residuals(graph, t, R)
        return np.einsum("ka,kab,kb->k", e, graph.information, e)
    rot = R[graph.j] - measurement_frames(graph, R)
    tr = translation_residuals(graph, t, R)
    return graph.kappa * np.einsum("kab,kab->k", rot, rot) + graph.tau * np.einsum("ka,ka->k", tr, tr)


def tls_weights(r2: np.ndarray, c2: float, mu: float) -> np.ndarray:
    """The TLS surrogate's weights (module docstring)."""
    inner, outer = mu / (mu + 1.0) * c2, (mu + 1.0) / mu * c2
    with np.errstate(over="ignore"):  # overflows only where r2 ≤ inner, which the first branch takes
        middle = np.sqrt(c2 * mu * (mu + 1.0) / np.maximum(r2, np.finfo(float).tiny)) - mu
    return np.where(r2 <= inner, 1.0, np.where(r2 >= outer, 0.0, np.clip(middle, 0.0, 1.0)))


def gm_weights(r2: np.ndarray, c2: float, mu: float) -> np.ndarray:
    """The Geman–McClure surrogate's weights (module docstring)."""
    return (mu * c2 / (r2 + mu * c2)) ** 2


def initial_mu(loss: str, r2_max: float, c2: float) -> float:
    """μ₀ of the module docstring (TLS: the surrogate convex over every residual seen)."""
    if loss == GNC_TLS:
        return c2 / max(2.0 * r2_max - c2, np.finfo(float).tiny)
    return max(1.0, 2.0 * r2_max / c2)


@dataclass(frozen=True)
class _Settings:
    """What every weighted solve shares: the gauge, the sparsity pattern of its systems (weights do
    not change it), the objective and RS/PS's stopping rules."""

    anchor: Anchor
    pattern: PosePattern
    information: str
    delta_threshold: float
    cost_threshold: float
    max_iterations: int
    lever: str


def weighted_graph(graph: PoseGraph, w: np.ndarray) -> PoseGraph:
    """``graph`` with κ, τ and the information of measurement k scaled by ``max(w_k, WEIGHT_FLOOR)``."""
    w = np.maximum(w, WEIGHT_FLOOR)
    info = None if graph.information is None else graph.information * w[:, None, None]
    return replace(graph, kappa=graph.kappa * w, tau=graph.tau * w, information=info)


def _weighted_solve(graph: PoseGraph, w: np.ndarray, t: np.ndarray, R: np.ndarray, s: _Settings,
                    iterations: int = 0) -> tuple[np.ndarray, np.ndarray, bool]:
    """RS, positions (13) and PS of the weighted problem from ``(t, R)``, each at most ``iterations``
    steps (0: :data:`INNER_ITERATIONS`)."""
    cap = iterations or INNER_ITERATIONS
    g = weighted_graph(graph, w)
    free = s.anchor.free
    translations = LaplacianSystem(g.n, g.i, g.j, g.tau, free, s.pattern)
    rs = rotation_synchronisation(g, R, free, s.delta_threshold, cap, s.pattern)
    t = positions(g, rs.R, s.anchor.t, free, translations)
    ps = pose_synchronisation(g, t, rs.R, free, s.information, s.delta_threshold, s.cost_threshold,
                              cap, s.lever, translations, s.pattern)
    return ps.t, ps.R, rs.converged and ps.converged


def _binary_descent(graph: PoseGraph, w: np.ndarray, t: np.ndarray, R: np.ndarray, c2: float, trusted: np.ndarray,
                    s: _Settings) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """μ → ∞: alternate a solve with binary weights and ``w_k = [r_k² ≤ c̄²]`` until the set is stable.
    The solve is the plain pipeline from the chordal initialisation on the kept measurements — not a
    warm start from the GNC path, whose estimate an outlier may have bent into a worse local minimum
    (intel, 10 % outliers: f 361.7 warm against 45.3 from chordal) — so the result is what RS+PS
    gives the inlier graph."""
    converged = False
    for _ in range(MAX_DESCENT):
        t, R, converged = _fresh_solve(graph, w, s)
        new = np.where((residuals(graph, t, R, s.information) <= c2) | trusted, 1.0, 0.0)
        if np.array_equal(new, w):
            return w, t, R, converged
        w = new
    return w, t, R, False


def _fresh_solve(graph: PoseGraph, w: np.ndarray, s: _Settings) -> tuple[np.ndarray, np.ndarray, bool]:
    """Chordal → RS → PS of the weighted problem."""
    fresh = solve(weighted_graph(graph, w), "rs+ps", "chordal", s.information, s.delta_threshold, s.cost_threshold,
                  s.max_iterations, s.lever)
    return fresh.t, fresh.R, fresh.converged


def _tls_descent(graph: PoseGraph, w: np.ndarray, t: np.ndarray, R: np.ndarray, c2: float, trusted: np.ndarray,
                 s: _Settings) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """:func:`_binary_descent`, then re-admission: the rejected measurements with ``r² ≤ a·c̄²`` for
    a = :data:`READMIT_FACTORS` in turn are tried back, and the new set (after its own descent) is
    kept if it is larger and every measurement in it has ``r² ≤ c̄²`` at its estimate — the
    maximum-consensus rule: of two sets that each pass the χ² test everywhere, the larger.  A group
    of inliers that an outlier bent away (each alone beyond c̄², together consistent) returns.  Not
    the TLS cost ``Σ min(r², c̄²)``: dropping a group that ties a region lets the rest relax by more
    than the c̄² each drop costs (torus3D with 5 % outliers: 52 inliers, r² ≤ 0.84 c̄² at the
    outlier-free optimum, rejected at a TLS cost 0.07 % below it).  The first try that does not
    give a larger consistent set ends it."""
    w, t, R, converged = _binary_descent(graph, w, t, R, c2, trusted, s)
    for factor in READMIT_FACTORS:
        r2 = residuals(graph, t, R, s.information)
        trial = np.where((w == 1.0) | (r2 <= factor * c2), 1.0, 0.0)
        if np.array_equal(trial, w):
            continue
        w2, t2, R2, converged2 = _binary_descent(graph, trial, t, R, c2, trusted, s)
        passes = (residuals(graph, t2, R2, s.information) <= c2) | trusted
        if np.sum(w2) <= np.sum(w) or not np.all(passes[w2 == 1.0]):
            break
        w, t, R, converged = w2, t2, R2, converged2
    return w, t, R, converged


def _update(loss: str, r2: np.ndarray, c2: float, mu: float, trusted: np.ndarray) -> np.ndarray:
    """New weights at μ, trusted measurements kept at 1."""
    w = tls_weights(r2, c2, mu) if loss == GNC_TLS else gm_weights(r2, c2, mu)
    w[trusted] = 1.0
    return w


def _finished(loss: str, w: np.ndarray, previous: np.ndarray, mu: float) -> bool:
    """The stopping rule of the module docstring."""
    if loss == GNC_TLS:
        return bool(np.all((w == 0.0) | (w == 1.0)) and np.array_equal(w, previous))
    return mu == 1.0 and float(np.max(np.abs(w - previous))) <= WEIGHT_TOL


def _check(graph: PoseGraph, robust: RobustOptions, trusted: np.ndarray) -> float:
    """c̄², after checking the options."""
    if robust.loss not in LOSSES:
        raise SwarmposeError(f"unknown robust loss {robust.loss!r} (choose from {', '.join(LOSSES)})")
    if not 0.0 < robust.confidence < 1.0:
        raise SwarmposeError(f"the confidence of the threshold must be in (0, 1), got {robust.confidence}")
    c2 = default_threshold(graph.dimension, robust.confidence) if robust.threshold is None else robust.threshold
    if not (np.isfinite(c2) and c2 > 0.0):
        raise SwarmposeError(f"the robust threshold must be a finite number > 0, got {c2}")
    return float(c2)


def trusted_measurements(graph: PoseGraph, trust_odometry: bool) -> np.ndarray:
    """``(m,)`` bool: measurements whose weight stays 1 (odometry: consecutive vertex ids)."""
    if not trust_odometry:
        return np.zeros(graph.m, dtype=bool)
    ids = np.arange(graph.n) if graph.ids is None else np.asarray(graph.ids)
    return np.abs(ids[graph.i] - ids[graph.j]) == 1


def solve_robust(
    graph: PoseGraph,
    robust: RobustOptions = RobustOptions(),
    information: str = ISOTROPIC,
    delta_threshold: float = DELTA_THRESHOLD,
    cost_threshold: float = COST_THRESHOLD,
    max_iterations: int = MAX_ITERATIONS,
    lever: str = LEVER_ESTIMATE,
    source: str | None = None,
) -> RobustSolution:
    """GNC (module docstring) around chordal → RS → PS; the other arguments are :func:`solve`'s."""
    trusted = trusted_measurements(graph, robust.trust_odometry)
    c2 = _check(graph, robust, trusted)
    start = time.perf_counter()
    plain = solve(graph, "rs+ps", "chordal", information, delta_threshold, cost_threshold, max_iterations, lever,
                  source)
    r2 = residuals(graph, plain.t, plain.R, information)
    w = np.ones(graph.m)
    if not np.any(r2[~trusted] > c2):
        return RobustSolution(plain, w, np.zeros(0, dtype=np.int64), c2, robust.loss, 0, 0.0, True)
    anchor = anchor_of(graph)
    settings = _Settings(anchor, PosePattern(graph.n, graph.i, graph.j, anchor.free), information, delta_threshold,
                         cost_threshold, max_iterations, lever)
    mu = initial_mu(robust.loss, float(np.max(r2[~trusted])), c2)
    t, R, updates, finished = plain.t, plain.R, 0, False
    while updates < MAX_OUTER and not finished:
        new = _update(robust.loss, r2, c2, mu, trusted)
        finished = _finished(robust.loss, new, w, mu)
        updates += 1
        w = new
        if not finished:
            t, R, _ = _weighted_solve(graph, w, t, R, settings)
            r2 = residuals(graph, t, R, information)
            mu = mu * MU_STEP if robust.loss == GNC_TLS else max(1.0, mu / MU_STEP)
    if robust.loss == GNC_TLS:
        w, t, R, converged = _tls_descent(graph, w, t, R, c2, trusted, settings)
    else:
        t, R, converged = _fresh_solve(graph, w, settings)
    final = _as_solution(graph, w, t, R, plain, converged and finished, time.perf_counter() - start)
    rejected = np.flatnonzero(w < REJECT_BELOW[robust.loss])
    return RobustSolution(final, w, rejected, c2, robust.loss, updates, mu, finished)


def _as_solution(graph: PoseGraph, w: np.ndarray, t: np.ndarray, R: np.ndarray, plain: Solution, converged: bool,
                 seconds: float) -> Solution:
    """The final estimate as a :class:`Solution` of the weighted objective."""
    from swarmpose.pgo.cost import objective, sesync_cost

    g = weighted_graph(graph, w)
    times = dict(plain.time_s)
    times["total"] = seconds
    return Solution(method="rs+ps", init=plain.init, information=plain.information, t=t, R=R,
                    cost=objective(g, t, R, plain.information), sesync=sesync_cost(g, t, R),
                    initial_cost=plain.initial_cost, iterations=dict(plain.iterations), converged=converged,
                    time_s=times)


def inlier_graph(graph: PoseGraph, rejected: np.ndarray) -> PoseGraph:
    """``graph`` without the ``rejected`` measurements (the others in their order)."""
    keep = np.ones(graph.m, dtype=bool)
    keep[rejected] = False

    def pick(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else a[keep]

    return replace(graph, i=graph.i[keep], j=graph.j[keep], t=graph.t[keep], R=graph.R[keep],
                   kappa=graph.kappa[keep], tau=graph.tau[keep], information=pick(graph.information),
                   rotation_source=pick(graph.rotation_source), lines=pick(graph.lines))
