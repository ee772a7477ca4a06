"""Rotations of either dimension: the one place where 2-D and 3-D part ways (d = 2 or 3).

Every function takes ``(..., d, d)`` matrices or ``(..., r)`` rotation vectors, r = d(d−1)/2 —
the axis-angle 3-vector in 3-D, the yaw as a 1-vector in 2-D — and dispatches on the trailing
shape to :mod:`swarmpose.geometry.so3` or :mod:`swarmpose.geometry.so2`.

Two families of rotation vectors live here:

* the exponential coordinates ``x = log(R)^∨`` (:func:`log`, :func:`exp`) of the consensus paper;
* the Gauss–Newton paper's δ = a·sinθ = s(R) (eq. (6), :func:`s_vector`) with its retraction
  Ψ (eq. (23), :func:`retract`), which carry over to 2-D as δ = sinθ, Ψ(δ) = rotation by arcsin δ,
  so one code path serves both dimensions.
"""

from __future__ import annotations

import numpy as np

from swarmpose.geometry import so2, so3


def rotation_dim(d: int) -> int:
    """Number of rotation-vector components r = d(d−1)/2 (3 in 3-D, 1 in 2-D)."""
    return d * (d - 1) // 2


def log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors of ``(..., d, d)`` rotations: ``(..., 3)`` axis-angle, ``(..., 1)`` yaw."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape[-1] == 3:
        return so3.log(R)
    return so2.log(R)[..., None]


def exp(x: np.ndarray) -> np.ndarray:
    """Inverse of :func:`log`: ``(..., 3)`` axis-angle or ``(..., 1)`` yaw to matrices."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape[-1] == 3:
        return so3.exp(x)
    return so2.exp(x[..., 0])


def angle(R: np.ndarray) -> np.ndarray:
    """Geodesic rotation angle θ ∈ [0, π] of ``(..., d, d)`` rotations."""
    return np.linalg.norm(log(R), axis=-1)


def project(M: np.ndarray) -> np.ndarray:
    """Nearest rotation to each ``(..., d, d)`` matrix (SVD with det fixed in 3-D)."""
    M = np.asarray(M, dtype=np.float64)
    return so3.project(M) if M.shape[-1] == 3 else so2.project(M)


def check(R: np.ndarray, what: str = "matrix", tol: float = 1e-6) -> np.ndarray:
    """Return ``R`` as float64 if every ``(..., d, d)`` matrix is a rotation within ``tol``, else
    raise :class:`~swarmpose.errors.GeometryError`."""
    R = np.asarray(R, dtype=np.float64)
    return (so3 if R.shape[-1] == 3 else so2).check_rotation(R, what, tol)


def random(rng: np.random.Generator, d: int, size: int | tuple[int, ...] = ()) -> np.ndarray:
    """Rotations drawn uniformly on SO(d)."""
    return (so3 if d == 3 else so2).random_rotations(rng, size)


def isotropic_noise(rng: np.random.Generator, d: int, std: float, size: int | tuple[int, ...] = ()) -> np.ndarray:
    """Isotropic random rotations of per-axis tangent std ``std`` (radians) on SO(d)."""
    return (so3 if d == 3 else so2).isotropic_noise(rng, std, size)


def s_vector(M: np.ndarray) -> np.ndarray:
    """The operator s(·) of eq. (4): vee of the skew part of ``(..., d, d)`` matrices → ``(..., r)``."""
    M = np.asarray(M, dtype=np.float64)
    if M.shape[-1] == 3:
        return so3.skew_vector(M)
    return (0.5 * (M[..., 1, 0] - M[..., 0, 1]))[..., None]


def cross(u: np.ndarray) -> np.ndarray:
    """The ``(..., d, r)`` matrix ``[u]×`` with ``−[δ]×·u = [u]×·δ`` (the M_k blocks of (53)).

    In 2-D δ is the rotation about z, so ``−δ·(e_z × u) = δ·(u_y, −u_x)``.
    """
    u = np.asarray(u, dtype=np.float64)
    if u.shape[-1] == 3:
        return so3.hat(u)
    return np.stack([u[..., 1], -u[..., 0]], axis=-1)[..., None]


def skew_jacobian(E: np.ndarray) -> np.ndarray:
    """``N(E) = ∂ s([w]×·E)/∂w`` of ``(..., d, d)`` matrices → ``(..., r, r)``.

    3-D: ``s([w]×E) = ½(tr(E)·I − E)·w`` (from ``[w]×A + Aᵀ[w]× = [(tr A·I − A)w]×``);
    2-D: ``s(w·J·E) = w·cos φ = w·tr(E)/2``.  At ``E = I`` both are the identity, which is the
    approximation Appendix A makes; the full-information solver keeps the exact N(E).
    """
    E = np.asarray(E, dtype=np.float64)
    tr = np.trace(E, axis1=-2, axis2=-1)
    if E.shape[-1] == 3:
        return 0.5 * (tr[..., None, None] * np.eye(3) - E)
    return (0.5 * tr)[..., None, None]


def rotate_vector_frame(C: np.ndarray) -> np.ndarray:
    """The ``(..., r, r)`` map ``Cᵀ`` on rotation vectors (``Cᵀ[x]×C = [Cᵀx]×``); 1 in 2-D."""
    C = np.asarray(C, dtype=np.float64)
    if C.shape[-1] == 3:
        return np.swapaxes(C, -1, -2)
    return np.ones(C.shape[:-2] + (1, 1))


def retract(R: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """``Ψ(δ_i)·R_i`` of eq. (23), with ‖δ_i‖ > 1 projected onto the unit sphere first.

    Ψ(δ) is the rotation by arcsin‖δ‖ ≤ π/2 about δ/‖δ‖ (eqs. (7), (15)).
    """
    R = np.asarray(R, dtype=np.float64)
    delta = np.asarray(delta, dtype=np.float64)
    if R.shape[-1] == 3:
        return so3.retraction(delta) @ R
    return so2.exp(np.arcsin(np.clip(delta[..., 0], -1.0, 1.0))) @ R
