"""SO(3): exp/log, quaternions, the interaction matrix L_x, the δ = a·sinθ parameterisation,
random rotations and rotation noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy import stats

from swarmpose.errors import GeometryError
from swarmpose.geometry import so3

PROPERTY = settings(max_examples=60, deadline=None, database=None)
EPS = np.finfo(np.float64).eps

# Strategies ------------------------------------------------------------------------------
finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)
unit3 = vec3.filter(lambda v: np.linalg.norm(v) > 1e-3).map(lambda v: v / np.linalg.norm(v))
# Angles in [0, π] with the ends over-represented: exactly 0 and π, and 1e-12 / π − 1e-9 away.
angles_closed = st.one_of(
    st.floats(0.0, math.pi),
    st.sampled_from([0.0, 1e-12, 1e-9, 1e-6, 1e-4, math.pi - 1e-6, math.pi - 1e-9, math.pi]),
)
# Angles in [0, π) for log∘exp (at exactly π the axis sign is ambiguous).
angles_open = st.one_of(
    st.floats(0.0, math.pi, exclude_max=True),
    st.sampled_from([0.0, 1e-12, 1e-6, 1e-4, math.pi - 1e-6, math.pi - 1e-9]),
)


def rotvec(axis: np.ndarray, angle: float) -> np.ndarray:
    return np.asarray(axis) * angle


def rodrigues(x: np.ndarray) -> np.ndarray:
    """Independent textbook exp for the cross-check (θ not tiny)."""
    theta = np.linalg.norm(x)
    K = so3.hat(x / theta)
    return np.eye(3) + math.sin(theta) * K + (1 - math.cos(theta)) * K @ K


# hat / vee / skew_vector -------------------------------------------------------------------
@PROPERTY
@given(vec3, vec3)
def test_hat_is_the_cross_product_and_vee_inverts_it(a, b):
    assert np.allclose(so3.hat(a) @ b, np.cross(a, b), atol=1e-15)
    assert np.array_equal(so3.vee(so3.hat(a)), a)
    assert np.array_equal(so3.hat(a), -so3.hat(a).T)


def test_hat_vee_are_batched():
    v = np.arange(24, dtype=float).reshape(2, 4, 3)
    H = so3.hat(v)
    assert H.shape == (2, 4, 3, 3)
    assert np.array_equal(so3.vee(H), v)
    assert np.array_equal(H[1, 2], so3.hat(v[1, 2]))


# exp / log -----------------------------------------------------------------------------------
@PROPERTY
@given(unit3, angles_closed)
@example(np.array([0.0, 0.0, 1.0]), math.pi)
@example(np.array([1.0, 0.0, 0.0]), math.pi - 1e-9)
@example(np.array([0.6, 0.0, 0.8]), 1e-12)
def test_exp_of_log_is_identity_on_so3(axis, angle):
    R = so3.exp(rotvec(axis, angle))
    back = so3.exp(so3.log(R))
    assert np.abs(back - R).max() <= 8 * EPS
    assert np.linalg.norm(so3.log(R)) <= math.pi + 4 * EPS


@PROPERTY
@given(unit3, angles_open)
@example(np.array([0.0, 1.0, 0.0]), math.pi - 1e-9)
@example(np.array([0.0, 0.0, 1.0]), 1e-12)
@example(np.array([0.0, 0.0, 1.0]), 0.0)
def test_log_of_exp_is_identity_below_pi(axis, angle):
    x = rotvec(axis, angle)
    assert np.abs(so3.log(so3.exp(x)) - x).max() <= 8 * EPS * max(1.0, angle)


def test_log_at_pi_returns_an_angle_pi_vector_on_the_axis():
    axis = np.array([2.0, -1.0, 2.0]) / 3.0
    x = so3.log(so3.exp(math.pi * axis))
    assert abs(np.linalg.norm(x) - math.pi) <= 8 * EPS
    assert abs(abs(x @ axis) - math.pi) <= 8 * EPS  # ±axis: both are log at θ = π


@PROPERTY
@given(unit3, st.floats(0.0, 50.0))
def test_exp_is_orthonormal_with_det_one(axis, angle):
    R = so3.exp(rotvec(axis, angle))
    assert np.abs(R.T @ R - np.eye(3)).max() <= 8 * EPS
    assert abs(np.linalg.det(R) - 1.0) <= 8 * EPS
    assert so3.rotation_error(R) <= 8 * EPS


@PROPERTY
@given(unit3, st.floats(1e-3, math.pi))
def test_exp_matches_rodrigues_and_angle_is_theta(axis, angle):
    x = rotvec(axis, angle)
    assert np.abs(so3.exp(x) - rodrigues(x)).max() <= 1e-14
    assert abs(so3.angle(so3.exp(x)) - angle) <= 1e-13


def test_exp_log_are_batched():
    rng = np.random.default_rng(3)
    x = rng.uniform(-1, 1, (4, 5, 3))
    R = so3.exp(x)
    assert R.shape == (4, 5, 3, 3)
    assert np.array_equal(R[2, 3], so3.exp(x[2, 3]))
    assert so3.log(R).shape == (4, 5, 3)
    assert np.allclose(so3.log(R), x, atol=1e-14)


# quaternions ---------------------------------------------------------------------------------
def test_quaternion_is_in_g2o_order():
    # 90° about z: (qx, qy, qz, qw) = (0, 0, sin 45°, cos 45°).
    q = np.array([0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)])
    R = so3.from_quaternion(q)
    assert np.allclose(R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    assert np.allclose(so3.to_quaternion(R), q, atol=1e-15)
    # identity is qw = 1, last
    assert np.array_equal(so3.to_quaternion(np.eye(3)), [0.0, 0.0, 0.0, 1.0])


@PROPERTY
@given(st.integers(0, 2**32 - 1))
def test_to_quaternion_agrees_with_scipy_at_every_angle(seed):
    """Against SciPy's ``Rotation`` (canonical sign), at 0, tiny, moderate and (near-)π angles."""
    from scipy.spatial.transform import Rotation

    axes = np.random.default_rng(seed).normal(size=(6, 3))
    angles = np.array([0.0, 1e-9, 1e-4, 1.0, math.pi - 1e-7, math.pi])
    R = so3.exp(axes / np.linalg.norm(axes, axis=1, keepdims=True) * angles[:, None])
    expected = Rotation.from_matrix(R).as_quat(canonical=True)
    got = so3.to_quaternion(R)
    for k in range(len(angles)):
        if abs(got[k, 3]) > 1e-6:  # at qw = 0 (θ = π) q and −q are both canonical
            assert np.allclose(got[k], expected[k], atol=1e-15)
        else:
            assert min(np.abs(got[k] - expected[k]).max(), np.abs(got[k] + expected[k]).max()) <= 1e-15


@PROPERTY
@given(st.tuples(finite, finite, finite, finite).map(np.array).filter(lambda q: np.linalg.norm(q) > 1e-2),
       st.floats(1e-3, 1e3))
def test_quaternion_round_trip_normalises_with_canonical_sign(q, scale):
    R = so3.from_quaternion(scale * q)
    assert so3.rotation_error(R) <= 16 * EPS
    assert np.allclose(R, so3.from_quaternion(-q), atol=1e-14)  # q and −q are the same rotation
    back = so3.to_quaternion(R)
    assert abs(np.linalg.norm(back) - 1.0) <= 4 * EPS
    assert back[3] >= 0.0  # canonical sign: qw ≥ 0
    unit = q / np.linalg.norm(q)
    if unit[3] < 0:
        unit = -unit
    if abs(unit[3]) > 1e-6:  # at qw = 0 both signs are canonical
        assert np.allclose(back, unit, atol=1e-14)
    assert np.allclose(so3.from_quaternion(back), R, atol=1e-14)


@pytest.mark.parametrize("q", [[0.0, 0.0, 0.0, 0.0], [1e-12, 0.0, -1e-12, 0.0]])
def test_near_zero_quaternion_is_a_clear_geometry_error(q):
    with pytest.raises(GeometryError, match=r"quaternion norm .* too close to zero to normalise"):
        so3.from_quaternion(np.array(q))


def test_zero_quaternion_inside_a_batch_is_an_error():
    qs = np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]])
    with pytest.raises(GeometryError, match="too close to zero"):
        so3.from_quaternion(qs)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_quaternion_is_a_geometry_error(bad):
    with pytest.raises(GeometryError, match="non-finite"):
        so3.from_quaternion(np.array([0.0, bad, 0.0, 1.0]))


# projection and rotation checks --------------------------------------------------------------
def test_project_returns_nearest_rotation_and_fixes_reflections():
    rng = np.random.default_rng(5)
    R = so3.random_rotations(rng, 20)
    noisy = R + 1e-3 * rng.normal(size=R.shape)
    P = so3.project(noisy)
    assert np.all(so3.rotation_error(P) < 1e-14)
    assert np.all(np.abs(P - R).max(axis=(1, 2)) < 1e-2)
    reflection = np.diag([1.0, 1.0, -1.0])
    assert abs(np.linalg.det(so3.project(reflection)) - 1.0) < 1e-14


def test_check_rotation_rejects_non_rotations():
    with pytest.raises(GeometryError, match="not a rotation"):
        so3.check_rotation(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(GeometryError, match="not a rotation"):
        so3.check_rotation(2 * np.eye(3))
    with pytest.raises(GeometryError, match="shape"):
        so3.check_rotation(np.eye(2))
    assert np.array_equal(so3.check_rotation(np.eye(3)), np.eye(3))


# interaction matrix L_x -----------------------------------------------------------------------
# Body frame: Ṙ = R·ω^, so R(dt) = exp(x^)·exp(ω^ dt) and d/dt log(R(dt)) at 0 must be L_x·ω.
# Five-point central difference with h = 1e-4: truncation h⁴·|f⁽⁵⁾|/30 ≈ 1e-17 (f is smooth,
# its derivatives O(1) for θ ≤ π − 0.01 and ‖ω‖ ≤ 2), rounding ≈ (18/12)·ε·|f|/h ≈ 1e-11 for
# |f| ≤ π.  Observed worst case over thousands of draws: 9e-12.  Tolerance 1e-9·(1 + ‖ω‖)
# leaves a 100× margin while the printed eq. (2) is off by ≥ 5e-2 (below).
FD_STEP = 1e-4
FD_TOL = 1e-9


def finite_difference_rate(x: np.ndarray, omega: np.ndarray, h: float = FD_STEP) -> np.ndarray:
    def f(dt: float) -> np.ndarray:
        return so3.log(so3.exp(x) @ so3.exp(omega * dt))

    return (-f(2 * h) + 8 * f(h) - 8 * f(-h) + f(-2 * h)) / (12 * h)


def printed_eq2(x: np.ndarray) -> np.ndarray:
    """Eq. (2) exactly as printed in the consensus paper (no factor θ in the last coefficient)."""
    theta = np.linalg.norm(x)
    U = so3.hat(x / theta)
    return np.eye(3) + theta / 2 * U + (1 - 0.25 * math.sin(theta) / math.sin(theta / 2) ** 2) * U @ U


omega3 = st.tuples(*[st.floats(-1.0, 1.0)] * 3).map(np.array)


@PROPERTY
@given(unit3, st.floats(1e-3, math.pi - 0.01), omega3)
@example(np.array([0.0, 0.0, 1.0]), math.pi - 0.01, np.array([1.0, 0.5, 0.0]))
@example(np.array([0.0, 0.0, 1.0]), 1.0, np.array([1.0, 0.0, 0.0]))
def test_interaction_matrix_matches_finite_differences(axis, angle, omega):
    x = rotvec(axis, angle)
    expected = finite_difference_rate(x, omega)
    assert np.abs(so3.interaction_matrix(x) @ omega - expected).max() <= FD_TOL * (1 + np.linalg.norm(omega))


@PROPERTY
@given(unit3, st.one_of(st.floats(1e-12, 9.9e-5), st.sampled_from([1e-12, 1e-9, 1e-6, 9.99e-5])), omega3)
def test_interaction_matrix_series_branch_matches_finite_differences(axis, angle, omega):
    x = rotvec(axis, angle)
    assert angle < so3.SMALL_ANGLE  # the series branch
    expected = finite_difference_rate(x, omega)
    assert np.abs(so3.interaction_matrix(x) @ omega - expected).max() <= FD_TOL * (1 + np.linalg.norm(omega))


def test_interaction_matrix_is_identity_at_zero_and_continuous_across_the_series_switch():
    assert np.array_equal(so3.interaction_matrix(np.zeros(3)), np.eye(3))
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    below = so3.interaction_matrix(axis * so3.SMALL_ANGLE * (1 - 1e-9))
    above = so3.interaction_matrix(axis * so3.SMALL_ANGLE * (1 + 1e-9))
    assert np.abs(below - above).max() < 1e-12


@PROPERTY
@given(unit3, st.floats(0.0, math.pi))
def test_interaction_matrix_inverts_the_right_jacobian(axis, angle):
    # J_r(x) = I − (1 − cosθ)/θ²·x^ + (θ − sinθ)/θ³·x^²  (independent closed form)
    x = rotvec(axis, angle)
    X = so3.hat(x)
    if angle < 1e-3:
        a, b = 0.5 - angle**2 / 24, 1 / 6 - angle**2 / 120
    else:
        a, b = (1 - math.cos(angle)) / angle**2, (angle - math.sin(angle)) / angle**3
    Jr = np.eye(3) - a * X + b * X @ X
    assert np.abs(so3.interaction_matrix(x) @ Jr - np.eye(3)).max() < 1e-12


def test_interaction_matrix_is_batched():
    x = np.random.default_rng(2).uniform(-1, 1, (3, 4, 3))
    x[0, 0] = 0.0
    L = so3.interaction_matrix(x)
    assert L.shape == (3, 4, 3, 3)
    assert np.array_equal(L[1, 2], so3.interaction_matrix(x[1, 2]))
    assert np.array_equal(L[0, 0], np.eye(3))


@pytest.mark.parametrize("angle", [1e-6, 0.3, 0.5, 2.0, 3.0])
def test_printed_eq2_fails_the_finite_difference_check(angle):
    """The known trap: eq. (2) as printed lacks the factor θ in the u^² coefficient.

    With ω ⟂ u, u^²ω = −ω and the printed form is off by |(θ − 1)/4 · sinθ / sin²(θ/2)|,
    which blows up as θ → 0 (the printed coefficient → −∞ instead of 0, so L_x ↛ I).
    """
    axis = np.array([0.0, 0.0, 1.0])
    omega = np.array([1.0, 0.0, 0.0])  # ⟂ axis
    x = rotvec(axis, angle)
    truth = finite_difference_rate(x, omega)
    printed_error = np.abs(printed_eq2(x) @ omega - truth).max()
    corrected_error = np.abs(so3.interaction_matrix(x) @ omega - truth).max()
    assert corrected_error <= FD_TOL * 2
    assert printed_error > 5e-2
    assert printed_error > 1e6 * FD_TOL


def test_printed_eq2_coincides_at_theta_one():
    # The two forms differ by the factor θ, so they agree only at θ = 1: a check that happens
    # to sample only θ ≈ 1 would miss the trap.
    x = np.array([0.0, 0.6, 0.8])
    assert np.allclose(printed_eq2(x), so3.interaction_matrix(x), atol=1e-15)


# δ = a·sinθ parameterisation: s(·), β, Ψ -------------------------------------------------------
def test_skew_vector_of_a_rotation_is_axis_times_sin():
    axis = np.array([2.0, 3.0, 6.0]) / 7.0
    for angle in (0.1, 1.0, 2.5):
        assert np.allclose(so3.skew_vector(so3.exp(axis * angle)), axis * math.sin(angle), atol=1e-15)
    A = np.arange(9.0).reshape(3, 3)
    assert np.array_equal(so3.hat(so3.skew_vector(A)), 0.5 * (A - A.T))


unit_ball = st.tuples(unit3, st.floats(0.0, 1.0)).map(lambda p: p[0] * p[1])


@PROPERTY
@given(unit_ball)
@example(np.array([0.0, 0.0, 1.0]))
@example(np.array([0.0, 0.0, 0.0]))
@example(np.array([1e-12, 0.0, 0.0]))
def test_retraction_is_a_rotation_whose_skew_vector_is_delta(delta):
    Psi = so3.retraction(delta)
    assert so3.rotation_error(Psi) <= 16 * EPS
    assert np.abs(so3.skew_vector(Psi) - delta).max() <= 4 * EPS
    # and it is the rotation about δ/‖δ‖ by arcsin‖δ‖ (δ = a·sinθ, θ ∈ [0, π/2]).  arcsin is
    # ill-conditioned at 1: an ulp of ‖δ‖ moves θ by ε/√(1 − ‖δ‖²), up to √(2ε) ≈ 2e-8.
    norm = float(np.linalg.norm(delta))
    if norm > 0:
        tol = 1e-14 + 8 * EPS / math.sqrt(max(1.0 - norm**2, EPS))
        assert np.abs(Psi - so3.exp(delta / norm * math.asin(min(norm, 1.0)))).max() <= tol


@PROPERTY
@given(unit3, st.floats(1.0, 1e6, exclude_min=True))
def test_retraction_projects_delta_longer_than_one(axis, norm):
    delta = axis * norm
    Psi = so3.retraction(delta)
    assert so3.rotation_error(Psi) <= 16 * EPS
    assert np.abs(so3.skew_vector(Psi) - axis).max() <= 8 * EPS  # projected onto the unit sphere
    assert np.allclose(so3.project_delta(delta), axis, atol=4 * EPS)
    assert abs(so3.angle(Psi) - math.pi / 2) <= 1e-7  # arcsin(1); angle() is ill-conditioned here


def test_retraction_is_batched_and_projects_rowwise():
    deltas = np.array([[0.1, 0.0, 0.0], [0.0, 3.0, 4.0], [0.0, 0.0, 0.0]])
    Psi = so3.retraction(deltas)
    assert Psi.shape == (3, 3, 3)
    assert np.allclose(so3.skew_vector(Psi), [[0.1, 0.0, 0.0], [0.0, 0.6, 0.8], [0.0, 0.0, 0.0]], atol=1e-15)


def test_beta_at_zero_and_one():
    assert so3.beta(0.0) == 0.5
    assert so3.beta(1.0) == 1.0
    assert np.isfinite(so3.beta(np.array([0.0, 1e-300, 1.0]))).all()


def test_beta_is_continuous_and_matches_eq8():
    # Near 0 the printed form (1 − √(1 − x²))/x² is 0/0; β must tend to 1/2 like 1/2 + x²/8.
    small = np.logspace(-300, -3, 200)
    assert np.all(np.abs(so3.beta(small) - (0.5 + small**2 / 8)) <= 1e-15 + small**4)
    # Elsewhere: both forms of eq. (8), (1 − √(1 − x²))/x² and (1 − cosθ)/sin²θ with θ = arcsin x.
    x = np.linspace(1e-3, 1.0, 2001)
    theta = np.arcsin(x)
    assert np.allclose(so3.beta(x), (1 - np.sqrt(1 - x**2)) / x**2, rtol=1e-9, atol=0)
    assert np.allclose(so3.beta(x), 2 * np.sin(theta / 2) ** 2 / np.sin(theta) ** 2, rtol=1e-12, atol=0)
    # monotone increasing, no jumps on a fine grid away from the x = 1 square-root cusp
    grid = np.linspace(0.0, 0.99, 100001)
    steps = np.diff(so3.beta(grid))
    assert np.all(steps >= 0) and steps.max() < 1e-3


# random rotations and noise -----------------------------------------------------------------------
def test_random_rotations_are_rotations_with_the_requested_shape():
    rng = np.random.default_rng(0)
    R = so3.random_rotations(rng, (4, 6))
    assert R.shape == (4, 6, 3, 3)
    assert np.all(so3.rotation_error(R) < 1e-14)
    assert so3.random_rotations(rng).shape == (3, 3)


def test_random_rotations_are_reproducible_by_seed():
    a = so3.random_rotations(np.random.default_rng(42), 10)
    b = so3.random_rotations(np.random.default_rng(42), 10)
    assert np.array_equal(a, b)


def test_random_rotations_are_uniform_haar():
    N = 20000
    R = so3.random_rotations(np.random.default_rng(12345), N)
    # E[R] = 0 under the Haar measure; each entry has variance 1/3, so the mean of N draws has
    # standard deviation √(1/(3N)) ≈ 0.0041: 5σ is 0.02.
    assert np.abs(R.mean(axis=0)).max() < 5 * math.sqrt(1 / (3 * N))
    # Rotation angle θ has density (1 − cosθ)/π, CDF (θ − sinθ)/π on [0, π].
    theta = so3.angle(R)
    haar_cdf = lambda t: (t - np.sin(t)) / math.pi  # noqa: E731
    assert stats.kstest(theta, haar_cdf).pvalue > 1e-3
    # the test has power: angles uniform on [0, π] (a classic non-uniform sampler) are rejected
    wrong = np.random.default_rng(12345).uniform(0, math.pi, N)
    assert stats.kstest(wrong, haar_cdf).pvalue < 1e-10


@pytest.mark.parametrize("std_deg", [math.sqrt(10.0), 20.0])
def test_isotropic_noise_has_covariance_std_squared_identity(std_deg):
    N = 20000
    std = math.radians(std_deg)
    eps = so3.log(so3.isotropic_noise(np.random.default_rng(7), std, N))
    assert eps.shape == (N, 3)
    cov = np.cov(eps.T)
    # Sample variance: sd std²·√(2/N) ≈ 1.0% of std²; covariances: sd std²/√N ≈ 0.7%.
    # 5σ bounds, on a fixed seed.
    assert np.all(np.abs(np.diag(cov) / std**2 - 1) < 5 * math.sqrt(2 / N))
    off = cov[~np.eye(3, dtype=bool)]
    assert np.all(np.abs(off) / std**2 < 5 / math.sqrt(N))
    assert np.abs(eps.mean(axis=0)).max() < 5 * std / math.sqrt(N)


def test_isotropic_noise_is_a_rotation_and_reproducible():
    a = so3.isotropic_noise(np.random.default_rng(1), 0.1, (2, 3))
    b = so3.isotropic_noise(np.random.default_rng(1), 0.1, (2, 3))
    assert a.shape == (2, 3, 3, 3)
    assert np.array_equal(a, b)
    assert np.all(so3.rotation_error(a) < 1e-14)
