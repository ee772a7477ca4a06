"""Definitions 1–3 (swarmpose.consensus.consistency): the checks return the size of the violation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmpose.consensus.consistency import fuse_graph, global_violation, pairwise_violation, yaw_windings
from swarmpose.consensus.equilibrium import minimal_violation
from swarmpose.consensus.law import locals_from_graph, stack
from swarmpose.errors import SwarmposeError
from swarmpose.geometry import so2, so3
from swarmpose.problem.graph import PoseGraph
from swarmpose.problem.scenario import Scenario
from swarmpose.tools.scenarios.generators import grid, paper_ring, random_geometric


def _perturb(graph: PoseGraph, k: int, angle: float, shift: np.ndarray) -> PoseGraph:
    """The graph with measurement k turned by ``angle`` about x and moved by ``shift``."""
    R = graph.R.copy()
    t = graph.t.copy()
    R[k] = R[k] @ so3.exp(np.array([angle, 0.0, 0.0]))
    t[k] = t[k] + shift
    return dataclasses.replace(graph, R=R, t=t)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 1000))
def test_noise_free_measurements_are_globally_consistent(seed: int) -> None:
    sc = random_geometric(25, seed=seed, noise_t=0.0, noise_r_deg=0.0)
    g = global_violation(sc.measurements)
    assert g["global_violation_x"] < 1e-7 and g["global_violation_t"] < 1e-9
    assert g["cycles"] == len(sc.edges) - 25 + 1
    p = pairwise_violation(sc.measurements)
    assert p["pairwise_violation_x"] < 1e-7 and p["pairwise_violation_t"] < 1e-9


def test_one_bad_measurement_shows_as_its_closure_error() -> None:
    sc = grid(3, 3, seed=1, noise_t=0.0, noise_r_deg=0.0)
    k = int(np.flatnonzero((sc.measurements.i == 4) & (sc.measurements.j == 5))[0])
    shift = np.array([0.0, 0.3, 0.4])
    bad = _perturb(sc.measurements, k, 0.05, shift)
    g = global_violation(bad)
    assert g["global_violation_x"] == pytest.approx(0.05, abs=1e-9)
    assert g["global_violation_t"] == pytest.approx(0.5, abs=1e-7)
    p = pairwise_violation(bad)
    assert p["pairwise_violation_x"] == pytest.approx(0.05, abs=1e-9)


def test_processing_makes_raw_measurements_pairwise_and_minimally_consistent() -> None:
    sc = paper_ring(5, seed=3)
    raw = stack(locals_from_graph(sc.measurements, "raw"))
    pw = stack(locals_from_graph(sc.measurements, "pairwise"))
    assert pairwise_violation(raw.processed_graph())["pairwise_violation_x"] > 1e-3
    assert pairwise_violation(pw.processed_graph())["pairwise_violation_x"] < 1e-12
    assert pairwise_violation(pw.processed_graph())["pairwise_violation_t"] < 1e-12
    assert minimal_violation(raw.rotation_offsets()) > 1e-3
    assert minimal_violation(pw.rotation_offsets()) < 1e-14
    # Pairwise is weaker than global: the noisy ring still does not close.
    assert global_violation(pw.processed_graph())["global_violation_x"] > 1e-3


def test_fusion_keeps_one_measurement_per_direction() -> None:
    sc = paper_ring(5, seed=0)
    g = sc.measurements
    doubled = dataclasses.replace(g, i=np.concatenate([g.i, g.i]), j=np.concatenate([g.j, g.j]),
                                  t=np.concatenate([g.t, g.t]), R=np.concatenate([g.R, g.R]),
                                  kappa=np.ones(2 * g.m), tau=np.ones(2 * g.m))
    f = fuse_graph(doubled)
    assert f.m == g.m and np.all(f.kappa == 2.0)
    np.testing.assert_allclose(f.t, fuse_graph(g).t, atol=1e-15)


def test_yaw_windings_detect_a_cycle_that_wraps() -> None:
    n = 5
    yaws = 2.0 * np.pi * np.arange(n) / n
    sc = paper_ring(n, seed=0, noise_t=0.0, noise_r_deg=0.0, dimension=2)
    wrapped = _with_yaws(sc, yaws)
    assert np.abs(yaw_windings(wrapped.measurements)).tolist() == [1]
    calm = _with_yaws(sc, np.radians([0.0, 30.0, 60.0, 20.0, -40.0]))
    assert yaw_windings(calm.measurements).tolist() == [0]
    with pytest.raises(SwarmposeError, match="2-D"):
        yaw_windings(paper_ring(5).measurements)


def _with_yaws(sc: Scenario, yaws: np.ndarray) -> Scenario:
    """The noise-free 2-D scenario with the given true yaws (measurements regenerated)."""
    assert sc.truth_t is not None
    R = so2.exp(yaws)
    g = sc.measurements
    Ri = R[g.i]
    t = np.einsum("kba,kb->ka", Ri, sc.truth_t[g.j] - sc.truth_t[g.i])
    graph = dataclasses.replace(g, t=t, R=np.swapaxes(Ri, 1, 2) @ R[g.j])
    return dataclasses.replace(sc, measurements=graph, truth_R=R)
