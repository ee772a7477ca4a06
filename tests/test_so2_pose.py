"""SO(2) and rigid-body poses in SE(3) and SE(2): compose, inverse, relative pose."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from swarmpose.errors import GeometryError
from swarmpose.geometry import pose, so2, so3

PROPERTY = settings(max_examples=60, deadline=None, database=None)
EPS = np.finfo(np.float64).eps

coord = st.floats(-100.0, 100.0, allow_nan=False)
unit = st.floats(-1.0, 1.0)
rotvec3 = st.tuples(unit, unit, unit).map(lambda v: np.array(v) * math.pi / math.sqrt(3))
t3 = st.tuples(coord, coord, coord).map(np.array)
t2 = st.tuples(coord, coord).map(np.array)
se3 = st.tuples(t3, rotvec3).map(lambda p: (p[0], so3.exp(p[1])))
se2 = st.tuples(t2, st.floats(-10.0, 10.0)).map(lambda p: (p[0], so2.exp(p[1])))
Pose = tuple[np.ndarray, np.ndarray]  # (t, R)


def close(a, b, scale=1.0):
    (ta, Ra), (tb, Rb) = a, b
    return np.abs(ta - tb).max() <= 1e-12 * max(1.0, scale) and np.abs(Ra - Rb).max() <= 1e-14


def identity(d: int) -> Pose:
    return np.zeros(d), np.eye(d)


# SO(2) -----------------------------------------------------------------------------------------
@PROPERTY
@given(st.floats(-1e3, 1e3))
def test_so2_exp_log_wrap(theta):
    R = so2.exp(theta)
    assert np.abs(R.T @ R - np.eye(2)).max() <= 4 * EPS
    assert abs(np.linalg.det(R) - 1.0) <= 4 * EPS
    wrapped = so2.wrap(theta)
    assert -math.pi < wrapped <= math.pi
    assert abs(math.remainder(theta - wrapped, 2 * math.pi)) <= 1e-12
    assert abs(so2.log(R) - wrapped) <= 1e-12 or abs(abs(wrapped) - math.pi) < 1e-12
    assert np.allclose(so2.exp(so2.log(R)), R, atol=4 * EPS)


@PROPERTY
@given(st.floats(-math.pi, math.pi, exclude_min=True))
def test_so2_log_of_exp_is_identity(theta):
    assert abs(so2.log(so2.exp(theta)) - theta) <= 4 * EPS


def test_so2_wrap_maps_minus_pi_to_pi_and_hat_is_the_generator():
    assert so2.wrap(-math.pi) == math.pi
    assert so2.wrap(3 * math.pi) == math.pi
    h = 1e-7
    assert np.allclose((so2.exp(h) - so2.exp(-h)) / (2 * h), so2.hat(1.0), atol=1e-8)


def test_so2_project_and_check_rotation():
    R = so2.exp(0.7)
    assert np.allclose(so2.project(3.0 * R + 1e-9), R, atol=1e-9)
    assert np.array_equal(so2.check_rotation(R), R)
    with pytest.raises(GeometryError, match="not a rotation"):
        so2.check_rotation(np.diag([1.0, -1.0]))
    with pytest.raises(GeometryError, match="shape"):
        so2.check_rotation(np.eye(3))


def test_so2_random_rotations_uniform_and_noise_covariance():
    N = 20000
    rng = np.random.default_rng(11)
    theta = so2.log(so2.random_rotations(rng, N))
    assert stats.kstest(theta, stats.uniform(loc=-math.pi, scale=2 * math.pi).cdf).pvalue > 1e-3
    std = math.radians(5.0)
    eps = so2.log(so2.isotropic_noise(rng, std, N))
    assert abs(eps.var() / std**2 - 1) < 5 * math.sqrt(2 / N)
    assert abs(eps.mean()) < 5 * std / math.sqrt(N)


def test_so2_is_batched():
    theta = np.linspace(-3, 3, 12).reshape(3, 4)
    R = so2.exp(theta)
    assert R.shape == (3, 4, 2, 2)
    assert np.allclose(so2.log(R), theta, atol=1e-15)
    assert so2.random_rotations(np.random.default_rng(0), (2, 5)).shape == (2, 5, 2, 2)


# SE(3) and SE(2) identities --------------------------------------------------------------------
@pytest.mark.parametrize("group", ["se3", "se2"])
def test_compose_and_inverse_identities(group):
    d = 3 if group == "se3" else 2
    strategy = se3 if group == "se3" else se2

    @PROPERTY
    @given(strategy, strategy, strategy)
    def check(a: Pose, b: Pose, c: Pose) -> None:
        e = identity(d)
        ia = pose.inverse(*a)
        assert close(pose.compose(*a, *ia), e, 100)
        assert close(pose.compose(*ia, *a), e, 100)
        assert close(pose.compose(*a, *e), a) and close(pose.compose(*e, *a), a)
        assert close(pose.inverse(*ia), a)
        # associativity
        ab_c = pose.compose(*pose.compose(*a, *b), *c)
        a_bc = pose.compose(*a, *pose.compose(*b, *c))
        assert close(ab_c, a_bc, 300)
        # (a∘b)⁻¹ = b⁻¹∘a⁻¹
        assert close(pose.inverse(*pose.compose(*a, *b)), pose.compose(*pose.inverse(*b), *ia), 300)
        # compose acts on points as p ↦ R·p + t
        p = np.arange(1.0, d + 1.0)
        ta, Ra = a
        tb, Rb = b
        tab, Rab = pose.compose(*a, *b)
        assert np.allclose(Rab @ p + tab, Ra @ (Rb @ p + tb) + ta, atol=1e-10)

    check()


@pytest.mark.parametrize("group", ["se3", "se2"])
def test_relative_pose_is_inverse_i_compose_j(group):
    strategy = se3 if group == "se3" else se2

    @PROPERTY
    @given(strategy, strategy)
    def check(a, b):
        ti, Ri = a
        tj, Rj = b
        rel = pose.relative(ti, Ri, tj, Rj)
        assert close(rel, pose.compose(*pose.inverse(ti, Ri), tj, Rj), 200)
        # the consensus paper's (R_iᵀ(t_j − t_i), R_iᵀR_j)
        assert np.allclose(rel[0], Ri.T @ (tj - ti), atol=1e-12) and np.allclose(rel[1], Ri.T @ Rj, atol=1e-15)
        # and it takes i back to j: i ∘ rel = j
        assert close(pose.compose(ti, Ri, *rel), b, 200)

    check()


def test_pose_functions_are_batched():
    rng = np.random.default_rng(4)
    t = rng.normal(size=(5, 3))
    R = so3.random_rotations(rng, 5)
    rt, rR = pose.relative(t[:-1], R[:-1], t[1:], R[1:])
    assert rt.shape == (4, 3) and rR.shape == (4, 3, 3)
    for k in range(4):
        one = pose.relative(t[k], R[k], t[k + 1], R[k + 1])
        assert np.array_equal(rt[k], one[0]) and np.array_equal(rR[k], one[1])
    it, iR = pose.inverse(t, R)
    assert np.allclose(pose.compose(t, R, it, iR)[0], 0, atol=1e-14)
