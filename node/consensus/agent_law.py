"""One agent's update law in plain Python floats: :func:`swarmpose.consensus.law.velocities` for
the hot path of an agent process (docs/consensus.md, "Hot path").

An agent's update is a few 3-vector operations per neighbour.  On arrays that small, numpy's
cost is its per-call overhead (array creation, dispatch, reductions: microseconds per call,
dozens of calls per step), not arithmetic, so :class:`AgentLaw` does the same maths with
floats and :mod:`math`, with everything constant precomputed once at start-up:

* rotation (1b)+(3b): ``ω_i = Σ_j x̂_j − d_i·x̂_i − Σ_j x̃'_ij`` (the offsets' sum is a constant),
  ``ẋ̂_i = L_{x̂_i}·ω_i`` with ``L_x·ω = ω + ½ x×ω + c(θ)/θ²·x×(x×ω)``
  (:func:`~swarmpose.geometry.so3.interaction_matrix`);
* translation, law (21): ``ν_i = Σ_j t̂_j − d_i·t̂_i + ½(Σ_j R̂_j t̃_ji − R̂_i Σ_j t̃_ij)``; law (3a):
  ``ν_i = Σ_j t̂_j − d_i·t̂_i − R̂_i Σ_j t̃'_ij``.

``R̂ v`` is Rodrigues' formula applied to the vector, ``v + s·(x×v) + k·(x×(x×v))`` with
``s = sinθ/θ`` and ``k = (1 − cosθ)/θ² = 2 sin²(θ/2)/θ²`` (the half-angle form has no
cancellation as θ → 0); below ``SMALL_ANGLE`` both are replaced by their Taylor series, and
nothing divides by anything that vanishes near θ = π.  The result equals the vectorised law
to rounding (the tests compare them to 1e-12 on random states, θ near 0 and near π).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from swarmpose.consensus.law import LocalMeasurements, check_choice
from swarmpose.geometry.so3 import SMALL_ANGLE

Vector = tuple[float, ...]


def _cross(a: Sequence[float], b: Sequence[float]) -> Vector:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _rodrigues(x: Sequence[float]) -> tuple[float, float]:
    """``(sinθ/θ, (1 − cosθ)/θ²)`` of an axis-angle vector, Taylor series below ``SMALL_ANGLE``."""
    theta2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
    if theta2 < SMALL_ANGLE * SMALL_ANGLE:
        return 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0
    if theta2 == math.inf:  # absurd but finite inputs: NaN, as numpy gives (math.sin(inf) would raise)
        return math.nan, math.nan
    theta = math.sqrt(theta2)
    half = math.sin(0.5 * theta)
    return math.sin(theta) / theta, 2.0 * half * half / theta2


def rotate3(x: Sequence[float], v: Sequence[float]) -> Vector:
    """``exp(x^)·v`` in 3-D (Rodrigues on the vector)."""
    s, k = _rodrigues(x)
    c1 = _cross(x, v)
    c2 = _cross(x, c1)
    return (v[0] + s * c1[0] + k * c2[0], v[1] + s * c1[1] + k * c2[1], v[2] + s * c1[2] + k * c2[2])


def rotate2(x: Sequence[float], v: Sequence[float]) -> Vector:
    """``exp(x)·v`` in 2-D (x = [yaw])."""
    c, s = math.cos(x[0]), math.sin(x[0])
    return (c * v[0] - s * v[1], s * v[0] + c * v[1])


def interaction3(x: Sequence[float], omega: Sequence[float]) -> Vector:
    """``L_x·ω`` of :func:`swarmpose.geometry.so3.interaction_matrix`, without forming the matrix."""
    theta2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
    if theta2 < SMALL_ANGLE * SMALL_ANGLE:
        coeff = 1.0 / 12.0 + theta2 / 720.0
    elif theta2 == math.inf:
        coeff = math.nan
    else:
        theta = math.sqrt(theta2)
        half = 0.5 * theta
        coeff = (1.0 - half * math.cos(half) / math.sin(half)) / theta2
    c1 = _cross(x, omega)
    c2 = _cross(x, c1)
    return tuple(omega[a] + 0.5 * c1[a] + coeff * c2[a] for a in range(3))


def _column_sums(rows: Sequence[Sequence[float]], width: int) -> Vector:
    return tuple(sum(row[a] for row in rows) for a in range(width))


class AgentLaw:
    """:func:`~swarmpose.consensus.law.velocities` of one agent with its constants precomputed.

    Built once from the agent's :class:`~swarmpose.consensus.law.LocalMeasurements` (after the
    start-up round); :meth:`velocities` then takes the agent's and its neighbours' estimates
    as float sequences, neighbours in the order of ``local.neighbours``.
    """

    def __init__(self, local: LocalMeasurements, mode: str = "pose", law: str = "21") -> None:
        check_choice(mode, law)
        self.mode, self.law = mode, law
        self.degree = local.degree
        self.d = local.dimension
        self.r = 3 if self.d == 3 else 1
        self.x_offset_sum = _column_sums(local.x_offset.tolist(), self.r)
        self.t_mine_sum = _column_sums(local.t_mine.tolist(), self.d)
        self.t_offset_sum = _column_sums(local.t_offset.tolist(), self.d)
        self.t_theirs: list[Vector] = [tuple(row) for row in local.t_theirs.tolist()]
        self._rotate = rotate3 if self.d == 3 else rotate2

    def velocities(self, t_i: Sequence[float], x_i: Sequence[float], t_nb: Sequence[Sequence[float]],
                   x_nb: Sequence[Sequence[float]]) -> tuple[Vector, Vector]:
        """``(ṫ̂_i, ẋ̂_i)`` of (1); the part the mode holds fixed is zero."""
        t_dot: Vector = (0.0,) * self.d
        x_dot: Vector = (0.0,) * self.r
        if self.mode != "rotation":
            t_dot = self._translation(t_i, x_i, t_nb, x_nb)
        if self.mode != "translation":
            x_dot = self._rotation(x_i, x_nb)
        return t_dot, x_dot

    def _translation(self, t_i: Sequence[float], x_i: Sequence[float], t_nb: Sequence[Sequence[float]],
                     x_nb: Sequence[Sequence[float]]) -> Vector:
        d, deg, rotate = self.d, self.degree, self._rotate
        diff = [sum(t[a] for t in t_nb) - deg * t_i[a] for a in range(d)]
        if self.law == "21":
            theirs = [rotate(x, v) for x, v in zip(x_nb, self.t_theirs, strict=True)]
            mine = rotate(x_i, self.t_mine_sum)
            return tuple(diff[a] + 0.5 * (sum(w[a] for w in theirs) - mine[a]) for a in range(d))
        offset = rotate(x_i, self.t_offset_sum)
        return tuple(diff[a] - offset[a] for a in range(d))

    def _rotation(self, x_i: Sequence[float], x_nb: Sequence[Sequence[float]]) -> Vector:
        r, deg = self.r, self.degree
        omega = tuple(sum(x[a] for x in x_nb) - deg * x_i[a] - self.x_offset_sum[a] for a in range(r))
        return interaction3(x_i, omega) if r == 3 else omega
