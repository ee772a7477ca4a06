"""Noise tools: η-scaling (58)/(59) and isotropic noise with weights from the noise levels."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from swarmpose.geometry import so2, so3
from swarmpose.geometry.pose import relative
from swarmpose.pgo.cost import sesync_cost
from swarmpose.pgo.noise import add_isotropic_noise, chain, scale_noise
from swarmpose.tools.formats.g2o import read_g2o, write_g2o
from tests.test_pgo_cost import random_graph


@pytest.mark.parametrize("d", [2, 3])
def test_eta_scaling_scales_the_noise(d: int) -> None:
    graph, t_ref, R_ref = random_graph(np.random.default_rng(d), d=d, rot_std=0.05, trans_std=0.1)
    same = scale_noise(graph, t_ref, R_ref, 1.0)
    assert np.allclose(same.t, graph.t, atol=1e-12) and np.allclose(same.R, graph.R, atol=1e-12)
    clean = scale_noise(graph, t_ref, R_ref, 0.0)
    assert sesync_cost(clean, t_ref, R_ref).total < 1e-20
    eta = 3.0
    noisy = scale_noise(graph, t_ref, R_ref, eta)
    t_bar, R_bar = relative(t_ref[graph.i], R_ref[graph.i], t_ref[graph.j], R_ref[graph.j])
    angle = so3.angle if d == 3 else (lambda R: np.abs(so2.log(R)))
    before = angle(np.swapaxes(R_bar, 1, 2) @ graph.R)
    after = angle(np.swapaxes(R_bar, 1, 2) @ noisy.R)
    assert np.allclose(after, eta * before, rtol=1e-9)
    assert np.allclose(noisy.t - t_bar, eta * (graph.t - t_bar), atol=1e-12)
    # The VERTEX guess is the measurements chained along the odometry.
    t0, R0 = chain(noisy)
    assert noisy.initial_t is not None and noisy.initial_R is not None
    assert np.array_equal(t0, noisy.initial_t) and np.array_equal(R0, noisy.initial_R)
    steps = relative(t0[:-1], R0[:-1], t0[1:], R0[1:])
    assert np.allclose(steps[0], noisy.t[: graph.n - 1], atol=1e-9)


def test_isotropic_noise_is_seeded_and_sets_ml_weights(tmp_path: Path) -> None:
    graph, t_ref, R_ref = random_graph(np.random.default_rng(2), n=200, loops=300, rot_std=0.0, trans_std=0.0)
    std_r, std_t = np.deg2rad(2.0), 0.05
    a = add_isotropic_noise(graph, np.random.default_rng(5), std_r, std_t, (t_ref, R_ref))
    b = add_isotropic_noise(graph, np.random.default_rng(5), std_r, std_t, (t_ref, R_ref))
    assert np.array_equal(a.t, b.t) and np.array_equal(a.R, b.R)
    assert np.allclose(a.kappa, 1.0 / (2.0 * std_r**2)) and np.allclose(a.tau, 1.0 / std_t**2)
    # The noise has the requested per-axis spread (500 samples each).
    t_bar, R_bar = relative(t_ref[graph.i], R_ref[graph.i], t_ref[graph.j], R_ref[graph.j])
    assert np.std(a.t - t_bar) == pytest.approx(std_t, rel=0.1)
    assert np.std(so3.log(np.swapaxes(R_bar, 1, 2) @ a.R)) == pytest.approx(std_r, rel=0.1)
    # Written and re-read, the information gives back the same κ and τ (SE-Sync convention).
    path = tmp_path / "noisy.g2o"
    write_g2o(path, a)
    again = read_g2o(path)
    assert np.allclose(again.kappa, a.kappa, rtol=1e-12) and np.allclose(again.tau, a.tau, rtol=1e-12)
    kept = add_isotropic_noise(graph, np.random.default_rng(5), std_r, std_t, None, set_weights=False)
    assert np.array_equal(kept.kappa, graph.kappa)


@pytest.mark.datasets
def test_chain_reproduces_the_dataset_vertex_guess(dataset: Callable[[str], Path]) -> None:
    graph = read_g2o(dataset("parking-garage.g2o"))
    assert graph.initial_t is not None and graph.initial_R is not None
    t, R = chain(graph)
    assert np.abs(t - graph.initial_t).max() < 1e-2
    assert np.abs(R - graph.initial_R).max() < 1e-4
