"""The agent's hot-path law (swarmpose.consensus.agent_law) against the vectorised law it replaces
on the agent (swarmpose.consensus.law.velocities/step, the reference), and the estimator's step."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmpose.consensus.agent_law import AgentLaw, interaction3, rotate2, rotate3
from swarmpose.consensus.estimator import ConsensusEstimator
from swarmpose.consensus.law import LocalMeasurements, step, velocities
from swarmpose.consensus.messages import State
from swarmpose.geometry import so2, so3
from swarmpose.problem.agent_file import ScenarioAgent
from swarmpose.tools.scenarios.generators import random_geometric

# Angle regimes of the rotation vectors: θ near 0 (on both sides of the Taylor cut-off), near π,
# between, and past π (an estimate is not wrapped).
REGIMES = {"tiny": (0.0, 1e-6), "cutoff": (0.5e-4, 2e-4), "near_pi": (math.pi - 1e-6, math.pi),
           "general": (0.0, 3.0), "past_pi": (math.pi, 5.5)}
TOL = 1e-12


def _vectors(rng: np.random.Generator, n: int, r: int, regime: str) -> np.ndarray:
    lo, hi = REGIMES[regime]
    if r == 1:
        return (rng.uniform(lo, hi, n) * rng.choice([-1.0, 1.0], n))[:, None]
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u * rng.uniform(lo, hi, n)[:, None]


def _case(seed: int, degree: int, d: int, regime: str) -> tuple[LocalMeasurements, tuple[np.ndarray, ...]]:
    rng = np.random.default_rng(seed)
    r = 3 if d == 3 else 1
    local = LocalMeasurements(agent=0, neighbours=np.arange(1, degree + 1), x_offset=_vectors(rng, degree, r, regime),
                              t_mine=rng.normal(0, 3, (degree, d)), t_theirs=rng.normal(0, 3, (degree, d)),
                              t_offset=rng.normal(0, 3, (degree, d)))
    state = (rng.normal(0, 5, d), _vectors(rng, 1, r, regime)[0], rng.normal(0, 5, (degree, d)),
             _vectors(rng, degree, r, regime))
    return local, state


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**31), degree=st.integers(1, 20), d=st.sampled_from([2, 3]),
       regime=st.sampled_from(sorted(REGIMES)), mode=st.sampled_from(["pose", "rotation", "translation"]),
       law=st.sampled_from(["21", "3a"]))
def test_agent_law_equals_the_vectorised_law(seed: int, degree: int, d: int, regime: str, mode: str,
                                             law: str) -> None:
    local, (t_i, x_i, t_nb, x_nb) = _case(seed, degree, d, regime)
    want_t, want_x = velocities(local, t_i, x_i, t_nb, x_nb, mode, law)
    got_t, got_x = AgentLaw(local, mode, law).velocities(t_i.tolist(), x_i.tolist(), t_nb.tolist(), x_nb.tolist())
    scale = 1.0 + float(np.abs(t_nb).max() + np.abs(x_nb).max())
    np.testing.assert_allclose(got_t, want_t, rtol=0, atol=TOL * scale)
    np.testing.assert_allclose(got_x, want_x, rtol=0, atol=TOL * scale)
    eps = 0.04
    step_t, step_x = step(local, t_i, x_i, t_nb, x_nb, eps, mode, law)
    np.testing.assert_allclose(t_i + eps * np.array(got_t), step_t, rtol=0, atol=TOL * scale)
    np.testing.assert_allclose(x_i + eps * np.array(got_x), step_x, rtol=0, atol=TOL * scale)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**31), regime=st.sampled_from(sorted(REGIMES)))
def test_rodrigues_and_interaction_match_the_matrices(seed: int, regime: str) -> None:
    rng = np.random.default_rng(seed)
    x, v = _vectors(rng, 1, 3, regime)[0], rng.normal(size=3)
    np.testing.assert_allclose(rotate3(x.tolist(), v.tolist()), so3.exp(x) @ v, rtol=0, atol=1e-14)
    np.testing.assert_allclose(interaction3(x.tolist(), v.tolist()), so3.interaction_matrix(x) @ v, rtol=0,
                               atol=1e-13)
    yaw = _vectors(rng, 1, 1, regime)[0]
    np.testing.assert_allclose(rotate2(yaw.tolist(), v[:2].tolist()), so2.exp(yaw[0]) @ v[:2], rtol=0, atol=1e-14)


def _started(d: int, seed: int = 4) -> tuple[ConsensusEstimator, dict[int, State]]:
    """Agent 0 of a random-geometric team, started with its neighbours' measurements; their states random."""
    sc = random_geometric(12, seed=seed, dimension=d)
    est = ConsensusEstimator(ScenarioAgent(sc, 0).local_problem())
    from swarmpose.consensus.messages import MeasurementSet

    g = sc.measurements
    theirs = {}
    for j in est.neighbours:
        rows = np.flatnonzero(g.i == j)
        theirs[j] = MeasurementSet(id=j, dimension=d, estimator="consensus", mode="pose", law="21",
                                   consistency="pairwise", to=g.j[rows], t=g.t[rows], R=g.R[rows])
    est.start(theirs)
    rng = np.random.default_rng(seed)
    r = 3 if d == 3 else 1
    latest = {j: State(id=j, inc=1, k=3, t=rng.normal(size=d), x=rng.normal(0, 0.5, r), stamp=1.0)
              for j in est.neighbours}
    return est, latest


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("staleness, rotation_scale", [(0.0, 1.0), (1.0, 1.0), (4.0, 0.25)])
def test_estimator_step_is_the_reference_step(d: int, staleness: float, rotation_scale: float) -> None:
    """The translation with the full ε, the rotation with ε shrunk by 1/staleness beyond one step."""
    est, latest = _started(d)
    assert est.local is not None and est.eps is not None
    nb = est.local.neighbours.tolist()
    t_nb, x_nb = np.stack([latest[j].t for j in nb]), np.stack([latest[j].x for j in nb])
    for _ in range(5):
        want_t, _ = step(est.local, est.t, est.x, t_nb, x_nb, est.eps)
        _, want_x = step(est.local, est.t, est.x, t_nb, x_nb, rotation_scale * est.eps)
        t_dot, x_dot = velocities(est.local, est.t, est.x, t_nb, x_nb)
        est.step(latest, staleness)
        np.testing.assert_allclose(est.t, want_t, rtol=0, atol=1e-12)
        np.testing.assert_allclose(est.x, want_x, rtol=0, atol=1e-12)
        assert est.residual() == pytest.approx(float(np.sqrt(np.sum(t_dot**2) + np.sum(x_dot**2))), rel=1e-12)
        assert est.t.dtype == np.float64 and est.x.dtype == np.float64


def test_absurd_neighbour_values_leave_the_estimate_finite() -> None:
    """Finite values so large that the law overflows (θ² = inf): the step is not taken, as before."""
    est, latest = _started(3)
    before_t, before_x = est.t.copy(), est.x.copy()
    j = est.neighbours[0]
    latest[j] = State(id=j, inc=1, k=4, t=np.full(3, 1e300), x=np.full(3, 1e300), stamp=2.0)
    est.step(latest)
    np.testing.assert_array_equal(est.t, before_t)
    np.testing.assert_array_equal(est.x, before_x)
    assert not math.isfinite(est.residual())
    est.step({**latest, j: State(id=j, inc=1, k=5, t=np.zeros(3), x=np.zeros(3), stamp=3.0)})
    assert np.all(np.isfinite(est.t)) and not np.array_equal(est.t, before_t)
