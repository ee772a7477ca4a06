"""SO(2) for the 2-D variant (consensus paper, Remark 1) and 2-D g2o files.

A planar rotation is a yaw angle θ; the 1-vector ``[θ]`` plays the part of the 3-D
axis-angle vector, and all rotation vectors are aligned, so the axis-angle dynamics are
linear (the interaction matrix is 1).
"""

from __future__ import annotations

import numpy as np

from swarmpose.errors import GeometryError


def wrap(theta: np.ndarray | float) -> np.ndarray:
    """Wrap angles to (−π, π]."""
    theta = np.asarray(theta, dtype=np.float64)
    wrapped = np.mod(theta + np.pi, 2.0 * np.pi) - np.pi
    return np.where(wrapped == -np.pi, np.pi, wrapped)


def exp(theta: np.ndarray | float) -> np.ndarray:
    """``(..., 2, 2)`` rotation matrices of yaw angles ``(...)``."""
    theta = np.asarray(theta, dtype=np.float64)
    c, s = np.cos(theta), np.sin(theta)
    R = np.empty(theta.shape + (2, 2))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = c, -s, s, c
    return R


def log(R: np.ndarray) -> np.ndarray:
    """Yaw angles in (−π, π] of ``(..., 2, 2)`` rotations."""
    R = np.asarray(R, dtype=np.float64)
    return np.arctan2(R[..., 1, 0], R[..., 0, 0])


def hat(theta: np.ndarray | float) -> np.ndarray:
    """``(..., 2, 2)`` skew matrix ``[[0, −θ], [θ, 0]]``."""
    theta = np.asarray(theta, dtype=np.float64)
    z = np.zeros_like(theta)
    return np.stack([np.stack([z, -theta], axis=-1), np.stack([theta, z], axis=-1)], axis=-2)


def project(M: np.ndarray) -> np.ndarray:
    """Nearest planar rotation to each ``(..., 2, 2)`` matrix."""
    M = np.asarray(M, dtype=np.float64)
    return exp(np.arctan2(M[..., 1, 0] - M[..., 0, 1], M[..., 0, 0] + M[..., 1, 1]))


def check_rotation(R: np.ndarray, what: str = "matrix", tol: float = 1e-6) -> np.ndarray:
    """Return ``R`` if every ``(..., 2, 2)`` matrix is a rotation within ``tol``, else raise."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape[-2:] != (2, 2):
        raise GeometryError(f"{what} has shape {R.shape}, expected (..., 2, 2)")
    if not np.all(np.isfinite(R)):
        raise GeometryError(f"{what} has a non-finite entry")
    with np.errstate(over="ignore", invalid="ignore"):  # entries near the float limit: an infinite error
        orth = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(2)).max(axis=(-1, -2))
        err = np.maximum(orth, np.abs(np.linalg.det(R) - 1.0))
    if np.any(err > tol):
        raise GeometryError(f"{what} is not a rotation (orthonormality/det error {float(np.max(err)):.3g})")
    return R


def random_rotations(rng: np.random.Generator, size: int | tuple[int, ...] = ()) -> np.ndarray:
    """Uniform random planar rotations."""
    shape = (size,) if isinstance(size, int) else tuple(size)
    return exp(rng.uniform(-np.pi, np.pi, size=shape))


def isotropic_noise(rng: np.random.Generator, std: float, size: int | tuple[int, ...] = ()) -> np.ndarray:
    """Planar rotations by ``N(0, std²)`` angles (std in radians)."""
    shape = (size,) if isinstance(size, int) else tuple(size)
    return exp(rng.normal(0.0, std, size=shape))
