"""SO(3): hat/vee, exp/log, quaternions, projections, the δ = a·sinθ parameterisation,
the axis-angle interaction matrix, and random rotations.

Every function is vectorised over leading batch axes (``(..., 3)`` vectors, ``(..., 3, 3)``
matrices) and works in float64.  :func:`exp` and :func:`log` are numpy (an agent process runs
them and never loads scipy: docs/consensus.md, "Start-up"); the quaternion conversions and
the random rotations use scipy's ``Rotation``, imported when first called.  Conventions:

* axis-angle ``x = θ·u`` with ``θ = ‖x‖``, ``R = exp(x^)`` (consensus paper, §II);
* quaternions in g2o order ``(qx, qy, qz, qw)``;
* body-frame angular velocity: ``Ṙ = R·ω^``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from swarmpose.errors import GeometryError

# Below this angle the closed forms are replaced by their Taylor series.
SMALL_ANGLE = 1e-4
# Quaternions shorter than this cannot be normalised meaningfully.
MIN_QUATERNION_NORM = 1e-8


def hat(v: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix ``v^`` of ``(..., 3)`` vectors, so that ``hat(a) @ b = a × b``."""
    v = np.asarray(v, dtype=np.float64)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def vee(S: np.ndarray) -> np.ndarray:
    """Inverse of :func:`hat` for skew-symmetric ``(..., 3, 3)`` matrices."""
    S = np.asarray(S, dtype=np.float64)
    return np.stack([S[..., 2, 1], S[..., 0, 2], S[..., 1, 0]], axis=-1)


def skew_vector(A: np.ndarray) -> np.ndarray:
    """The operator ``s(A)`` of the Gauss–Newton paper, eq. (4): ``vee(Skew(A))``.

    For a rotation ``R = exp(θ·a^)`` this is ``a·sinθ`` (the δ of eq. (6)).
    """
    A = np.asarray(A, dtype=np.float64)
    return 0.5 * np.stack(
        [A[..., 2, 1] - A[..., 1, 2], A[..., 0, 2] - A[..., 2, 0], A[..., 1, 0] - A[..., 0, 1]],
        axis=-1,
    )


def _batched(fn: Callable[[np.ndarray], np.ndarray], arr: np.ndarray, tail: int) -> np.ndarray:
    """Apply a scipy Rotation conversion that takes a 1-D batch to any leading batch shape."""
    lead = arr.shape[: arr.ndim - tail]
    flat = arr.reshape((-1,) + arr.shape[arr.ndim - tail :])
    out = fn(flat)
    return out.reshape(lead + out.shape[1:])


def _rotation_class() -> Any:
    """scipy's ``Rotation`` (imported on first use: the agent's code paths never need it)."""
    from scipy.spatial.transform import Rotation

    return Rotation


def exp(x: np.ndarray) -> np.ndarray:
    """Rotation matrices ``exp(x^)`` of axis-angle vectors ``(..., 3)`` (Rodrigues).

    ``R = I + (sinθ/θ)·x^ + (2 sin²(θ/2)/θ²)·x^²``: the half-angle form of ``(1 − cosθ)/θ²`` has no
    cancellation as θ → 0; below ``SMALL_ANGLE`` both coefficients are their Taylor series.
    """
    x = np.asarray(x, dtype=np.float64)
    theta2 = np.sum(x * x, axis=-1)
    small = theta2 < SMALL_ANGLE * SMALL_ANGLE
    theta = np.sqrt(np.where(small, 1.0, theta2))
    half = np.sin(0.5 * theta)
    s = np.where(small, 1.0 - theta2 / 6.0, np.sin(theta) / theta)
    k = np.where(small, 0.5 - theta2 / 24.0, 2.0 * half * half / (theta * theta))
    X = hat(x)
    return np.eye(3) + s[..., None, None] * X + k[..., None, None] * (X @ X)


def _quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(qx, qy, qz, qw)`` of ``(m, 3, 3)`` rotations, from the largest of
    ``(R_00, R_11, R_22, tr R)`` (Shepperd/Markley, as scipy does): no cancellation at any angle."""
    diag = np.stack([R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]], axis=-1)
    trace = diag.sum(axis=-1)
    choice = np.argmax(np.concatenate([diag, trace[..., None]], axis=-1), axis=-1)
    q = np.empty((len(R), 4))
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        rows = choice == i
        Ri = R[rows]
        q[rows, i] = 1.0 - trace[rows] + 2.0 * Ri[:, i, i]
        q[rows, j] = Ri[:, j, i] + Ri[:, i, j]
        q[rows, k] = Ri[:, k, i] + Ri[:, i, k]
        q[rows, 3] = Ri[:, k, j] - Ri[:, j, k]
    rows = choice == 3
    Rt = R[rows]
    q[rows, 0] = Rt[:, 2, 1] - Rt[:, 1, 2]
    q[rows, 1] = Rt[:, 0, 2] - Rt[:, 2, 0]
    q[rows, 2] = Rt[:, 1, 0] - Rt[:, 0, 1]
    q[rows, 3] = 1.0 + trace[rows]
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def log(R: np.ndarray) -> np.ndarray:
    """Axis-angle vectors ``log(R)^∨`` with ``θ ∈ [0, π]``.

    Goes through the quaternion, which is accurate both as θ → 0 and as θ → π, where the
    textbook formula ``θ/(2 sinθ)·(R − Rᵀ)`` loses all precision: ``θ = 2·atan2(‖q_v‖, q_w)``
    with ``q_w ≥ 0``, ``x = θ/sin(θ/2)·q_v`` (its Taylor series ``2 + θ²/12 + 7θ⁴/2880`` for small θ).
    """
    R = np.asarray(R, dtype=np.float64)
    q = _quaternion(R.reshape(-1, 3, 3)).reshape(R.shape[:-2] + (4,))
    q = np.where(q[..., 3:4] < 0.0, -q, q)
    vec = q[..., :3]
    theta = 2.0 * np.arctan2(np.linalg.norm(vec, axis=-1), q[..., 3])
    small = theta <= 1e-3
    safe = np.where(small, 1.0, theta)
    scale = np.where(small, 2.0 + theta**2 / 12.0 + 7.0 * theta**4 / 2880.0, safe / np.sin(0.5 * safe))
    return scale[..., None] * vec


def angle(R: np.ndarray) -> np.ndarray:
    """Geodesic rotation angle θ ∈ [0, π] of ``(..., 3, 3)`` rotations."""
    return np.linalg.norm(log(R), axis=-1)


def _quaternion_norms(q: np.ndarray) -> np.ndarray:
    """``‖q‖`` of ``(..., 4)`` quaternions; infinite where it overflows (entries near the float limit)."""
    with np.errstate(over="ignore"):
        return np.linalg.norm(q, axis=-1)


def quaternion_problem(q: np.ndarray) -> tuple[int, str] | None:
    """The first of ``(m, 4)`` finite quaternions that cannot be normalised, and why (for a reader's
    message naming its line), or None."""
    norms = _quaternion_norms(np.asarray(q, dtype=np.float64))
    bad = np.flatnonzero(~(norms >= MIN_QUATERNION_NORM) | ~np.isfinite(norms))
    if not bad.size:
        return None
    k = int(bad[0])
    return k, "has (near) zero norm" if norms[k] < MIN_QUATERNION_NORM else "is too large to normalise"


def from_quaternion(q: np.ndarray) -> np.ndarray:
    """Rotation matrices from quaternions in g2o order ``(qx, qy, qz, qw)``, normalised first.

    Raises :class:`GeometryError` for a quaternion of (near) zero norm, of a norm beyond the floats,
    or of non-finite entries.
    """
    q = np.asarray(q, dtype=np.float64)
    norms = _quaternion_norms(q)
    if not np.all(np.isfinite(q)):
        raise GeometryError("quaternion has a non-finite entry")
    if np.any(norms < MIN_QUATERNION_NORM):
        raise GeometryError(f"quaternion norm {float(np.min(norms)):.3g} is too close to zero to normalise")
    if not np.all(np.isfinite(norms)):
        raise GeometryError("quaternion is too large to normalise (its norm overflows)")
    q = q / norms[..., None]
    return _batched(lambda f: _rotation_class().from_quat(f).as_matrix(), q, 1)


def from_roll_pitch_yaw(rpy: np.ndarray) -> np.ndarray:
    """Rotation matrices ``R_z(yaw)·R_y(pitch)·R_x(roll)`` of ``(..., 3)`` angles ``(roll, pitch, yaw)``.

    The convention of TORO's ``VERTEX3``/``EDGE3`` lines (and of GTSAM's ``Rot3::Ypr``): roll
    about x first, then pitch about y, then yaw about z, all about the fixed axes.
    """
    rpy = np.asarray(rpy, dtype=np.float64)
    c, s = np.cos(rpy), np.sin(rpy)
    cr, cp, cy = c[..., 0], c[..., 1], c[..., 2]
    sr, sp, sy = s[..., 0], s[..., 1], s[..., 2]
    rows = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def to_quaternion(R: np.ndarray) -> np.ndarray:
    """Quaternions ``(qx, qy, qz, qw)`` with ``qw ≥ 0`` of ``(..., 3, 3)`` rotations (Shepperd's
    largest-component choice, as :func:`log`; no SciPy import on an exporter's or observer's path)."""
    R = np.asarray(R, dtype=np.float64)
    q = _quaternion(R.reshape(-1, 3, 3)).reshape(R.shape[:-2] + (4,))
    return np.where(q[..., 3:4] < 0.0, -q, q)


def project(M: np.ndarray) -> np.ndarray:
    """Nearest rotation (Frobenius norm) to each ``(..., 3, 3)`` matrix: SVD with det fixed."""
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=np.float64))
    d = np.sign(np.linalg.det(U @ Vt))
    d = np.where(d == 0.0, 1.0, d)
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    return U @ Vt


def rotation_error(R: np.ndarray) -> np.ndarray:
    """How far each matrix is from SO(3): ``max(‖RᵀR − I‖_max, |det R − 1|)``."""
    R = np.asarray(R, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):  # entries near the float limit: an infinite error
        orth = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-1, -2))
        return np.maximum(orth, np.abs(np.linalg.det(R) - 1.0))


def check_rotation(R: np.ndarray, what: str = "matrix", tol: float = 1e-6) -> np.ndarray:
    """Return ``R`` as float64 if every matrix is a rotation within ``tol``, else raise."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape[-2:] != (3, 3):
        raise GeometryError(f"{what} has shape {R.shape}, expected (..., 3, 3)")
    if not np.all(np.isfinite(R)):
        raise GeometryError(f"{what} has a non-finite entry")
    err = rotation_error(R)
    if np.any(err > tol):
        raise GeometryError(f"{what} is not a rotation (orthonormality/det error {float(np.max(err)):.3g})")
    return R


def interaction_matrix(x: np.ndarray) -> np.ndarray:
    """Interaction matrix ``L_x`` of the consensus paper's eq. (2), corrected.

    With body-frame angular velocity (``Ṙ = R ω^``, ``R = exp(x^)``), the axis-angle vector
    evolves as ``ẋ = L_x ω`` where ``L_x`` is the inverse right Jacobian of SO(3)::

        L_x = I + (θ/2)·u^ + (1 − (θ/2)·cot(θ/2))·u^²
            = I + (θ/2)·u^ + (1 − (θ/4)·sinθ / sin²(θ/2))·u^².

    Eq. (2) as printed reads ``1 − (1/4)·sinθ/sin²(θ/2)`` in the last coefficient, which
    lacks the factor θ: it tends to −∞ as θ → 0 instead of to 0, so ``L_x → I`` fails.
    In terms of ``x^`` the last coefficient is ``c(θ)/θ²`` with
    ``c(θ)/θ² = 1/12 + θ²/720 + O(θ⁴)`` used below ``SMALL_ANGLE``.  ``L_x`` is singular
    at θ = 2π (the paper's 𝕊₂π); callers keep θ < 2π.
    """
    x = np.asarray(x, dtype=np.float64)
    theta = np.linalg.norm(x, axis=-1)
    small = theta < SMALL_ANGLE
    safe = np.where(small, 1.0, theta)
    half = 0.5 * safe
    coeff_big = (1.0 - half * np.cos(half) / np.sin(half)) / safe**2
    coeff_small = 1.0 / 12.0 + theta**2 / 720.0
    coeff = np.where(small, coeff_small, coeff_big)
    X = hat(x)
    return np.eye(3) + 0.5 * X + coeff[..., None, None] * (X @ X)


def beta(norm_delta: np.ndarray | float) -> np.ndarray:
    """β(‖δ‖) of the Gauss–Newton paper's eq. (8), for ‖δ‖ ≤ 1.

    ``(1 − √(1 − ‖δ‖²))/‖δ‖²`` cancels catastrophically as ‖δ‖ → 0; the equal form
    ``1/(1 + √(1 − ‖δ‖²))`` is exact there (β(0) = 1/2) and at ‖δ‖ = 1 (β = 1).
    """
    d2 = np.clip(np.asarray(norm_delta, dtype=np.float64) ** 2, 0.0, 1.0)
    return 1.0 / (1.0 + np.sqrt(1.0 - d2))


def project_delta(delta: np.ndarray) -> np.ndarray:
    """Project δ vectors with ‖δ‖ > 1 onto the unit sphere (Algorithm 1, line 9)."""
    delta = np.asarray(delta, dtype=np.float64)
    norms = np.linalg.norm(delta, axis=-1, keepdims=True)
    return np.where(norms > 1.0, delta / np.where(norms > 1.0, norms, 1.0), delta)


def retraction(delta: np.ndarray) -> np.ndarray:
    """Ψ(δ) = I + δ^ + β(‖δ‖)·δ^² of eqs. (7)/(15), after the ‖δ‖ ≤ 1 projection.

    Ψ(δ) is the rotation about δ/‖δ‖ by θ = arcsin‖δ‖ ∈ [0, π/2], so ``s(Ψ(δ)) = δ``.
    """
    delta = project_delta(delta)
    D = hat(delta)
    b = beta(np.linalg.norm(delta, axis=-1))
    return np.eye(3) + D + b[..., None, None] * (D @ D)


def random_rotations(rng: np.random.Generator, size: int | tuple[int, ...] = ()) -> np.ndarray:
    """Rotations drawn uniformly (Haar measure) on SO(3), as in the consensus paper's §VI."""
    shape = (size,) if isinstance(size, int) else tuple(size)
    count = int(np.prod(shape)) if shape else 1
    mats = _rotation_class().random(count, random_state=rng).as_matrix()
    return mats.reshape(shape + (3, 3))


def isotropic_noise(rng: np.random.Generator, std: float, size: int | tuple[int, ...] = ()) -> np.ndarray:
    """Isotropic random rotations ``exp(ε^)`` with ``ε ~ N(0, std²·I₃)`` (std in radians).

    This is the wrapped-normal approximation of the isotropic Langevin distribution both
    papers use: its covariance in the tangent space is ``std²·I₃`` (the consensus paper
    quotes ``10·I deg²``, i.e. ``std = √10°``), the RMS rotation angle is ``√3·std``, and
    for the concentrations of interest (std ≲ 20°) it is indistinguishable from Langevin.
    """
    shape = (size,) if isinstance(size, int) else tuple(size)
    eps = rng.normal(0.0, std, size=shape + (3,))
    return exp(eps)
