"""Seeded lattice pose graphs of a given size, for the small-graph rows of ``swarmpose bench solve``.

``lattice(n, dimension)`` places n poses on the most nearly cubic (3-D) or square (2-D) integer
lattice with exactly n points, unit spacing, and measures every pair of lattice neighbours once
(``i → j`` with i < j): an SE(2) graph on a planar lattice, or an SE(3) graph on a spatial one.
Poses are numbered along a boustrophedon path, so consecutive ids are neighbours — as the
odometry chain of a recorded trajectory, which GTSAM's 2-D initialisation (``lago.initialize``)
takes as its spanning tree.  Orientations are uniform on SO(d); each measurement is the true
relative pose with ``N(0, σ_t²I)`` translation noise and isotropic rotation noise of per-axis
std σ_R (:func:`swarmpose.geometry.rotation.isotropic_noise`), weighted as ``swarmpose scenario
perturb --weights noise`` does: τ = 1/σ_t², κ = 1/(2σ_R²).
"""

from __future__ import annotations

import math

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.geometry import pose, rotation
from swarmpose.problem.graph import PoseGraph

NOISE_T = 0.05  # m
NOISE_R_DEG = 2.0


def lattice_shape(n: int, dimension: int) -> tuple[int, ...]:
    """The sides ``a ≤ b (≤ c)`` with product n whose largest / smallest ratio is least."""
    if n < 2 or dimension not in (2, 3):
        raise SwarmposeError(f"a lattice needs n ≥ 2 poses in 2 or 3 dimensions (got n = {n}, d = {dimension})")
    divisors = [a for a in range(1, n + 1) if n % a == 0]
    shapes: list[tuple[int, ...]]
    if dimension == 2:
        shapes = [(a, n // a) for a in divisors if a * a <= n]
    else:
        shapes = [(a, b, n // (a * b)) for a in divisors for b in divisors
                  if a <= b and (n // a) % b == 0 and b <= n // (a * b)]
    return min(shapes, key=lambda s: (s[-1] / s[0], s))


def boustrophedon(shape: tuple[int, ...]) -> np.ndarray:
    """Pose ids on a lattice of ``shape``: a path that reverses direction in every other row
    (and layer), so consecutive ids are lattice neighbours."""
    if len(shape) == 1:
        return np.arange(shape[0])
    inner = boustrophedon(shape[1:])
    out = np.empty(shape, dtype=np.int64)
    for r in range(shape[0]):
        out[r] = (inner if r % 2 == 0 else inner.size - 1 - inner) + r * inner.size
    return out


def lattice_edges(shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``(positions (n, len(shape)), edges (m, 2))``: lattice coordinates of every id and the
    neighbour pairs ``(i, j)``, i < j, sorted."""
    ids = boustrophedon(shape)
    n = ids.size
    coordinates = np.empty((n, len(shape)))
    coordinates[ids.ravel()] = np.stack(np.unravel_index(np.arange(n), shape), axis=1)
    pairs = []
    for axis, side in enumerate(shape):
        lower = np.take(ids, np.arange(side - 1), axis=axis).ravel()
        upper = np.take(ids, np.arange(1, side), axis=axis).ravel()
        pairs.append(np.stack([np.minimum(lower, upper), np.maximum(lower, upper)], axis=1))
    edges = np.concatenate(pairs)
    return coordinates, edges[np.lexsort((edges[:, 1], edges[:, 0]))]


def lattice(n: int, dimension: int, seed: int = 0, noise_t: float = NOISE_T,
            noise_r_deg: float = NOISE_R_DEG) -> tuple[PoseGraph, np.ndarray, np.ndarray]:
    """The module docstring's graph of n poses: ``(graph, true t (n, d), true R (n, d, d))``."""
    shape = lattice_shape(n, dimension)
    rng = np.random.default_rng(seed)
    coordinates, edges = lattice_edges(shape)
    t = np.zeros((n, dimension))
    t[:, : len(shape)] = coordinates
    R = rotation.random(rng, dimension, n)
    i, j = edges[:, 0], edges[:, 1]
    rel_t, rel_R = pose.relative(t[i], R[i], t[j], R[j])
    m = i.size
    rel_t = rel_t + rng.normal(0.0, noise_t, (m, dimension))
    rel_R = rel_R @ rotation.isotropic_noise(rng, dimension, math.radians(noise_r_deg), m)
    tau = np.full(m, 1.0 / noise_t**2) if noise_t > 0 else np.ones(m)
    kappa = np.full(m, 1.0 / (2.0 * math.radians(noise_r_deg) ** 2)) if noise_r_deg > 0 else np.ones(m)
    return PoseGraph(dimension, n, i, j, rel_t, rel_R, kappa=kappa, tau=tau), t, R
