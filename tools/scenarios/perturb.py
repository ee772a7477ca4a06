"""Noisy variants of a pose graph for the Gauss–Newton paper's experiments (``scenario perturb``).

* :func:`perturb` with ``eta``: the paper's (58)/(59), the measurement noise relative to a
  reference solution scaled by η (the reference defaults to the graph's RS+PS solution);
* with ``rotation_deg``/``translation``: isotropic rotation noise (per-axis std, random axes) and
  Gaussian translation noise on the reference's noise-free measurements, or on the graph's own
  without a reference (Appendix I); the weights follow the noise or stay.

The result holds the new edges and a VERTEX guess chained along them (odometry first).
"""

from __future__ import annotations

import numpy as np

from swarmpose.errors import InputError, SwarmposeError
from swarmpose.pgo.noise import add_isotropic_noise, scale_noise
from swarmpose.pgo.pipeline import solve
from swarmpose.problem.graph import PoseGraph
from swarmpose.tools.formats.g2o import read_g2o


def reference_poses(graph: PoseGraph, path: str | None) -> tuple[np.ndarray, np.ndarray]:
    """The reference poses: from ``path``'s VERTEX lines, or this graph's RS+PS solution."""
    if path is None:
        solution = solve(graph)
        return solution.t, solution.R
    ref = read_g2o(path)
    if ref.initial_R is None or ref.initial_t is None:
        raise InputError(path, None, "reference has no VERTEX lines")
    ids = np.arange(graph.n) if graph.ids is None else graph.ids
    ref_ids = np.arange(ref.n) if ref.ids is None else ref.ids
    if ref.dimension != graph.dimension or not np.array_equal(ids, ref_ids):
        raise InputError(path, None, f"reference poses do not match the {graph.dimension}-D vertex ids of the input")
    return ref.initial_t, ref.initial_R


def perturb(graph: PoseGraph, eta: float | None = None, rotation_deg: float | None = None,
            translation: float | None = None, reference: str | None = None, seed: int = 0,
            noise_weights: bool = True, source: str | None = None) -> tuple[PoseGraph, str]:
    """A noisy variant of ``graph`` (module docstring) and a phrase saying which noise it has.

    Give either ``eta``, or ``rotation_deg`` and/or ``translation``; ``reference`` is a solution's
    g2o file; ``noise_weights``: information from the noise levels, else the graph's own; ``source``
    names the graph in errors.
    """
    isotropic = rotation_deg is not None or translation is not None
    if (eta is None) == (not isotropic):
        raise SwarmposeError("give either --eta, or --rot-noise-deg and --trans-noise")
    graph.check_connected(source)
    if eta is not None:
        if not np.isfinite(eta) or eta < 0.0:
            raise SwarmposeError(f"--eta must be a finite number ≥ 0, got {eta}")
        return scale_noise(graph, *reference_poses(graph, reference), eta), f"η = {eta:g}"
    deg, sigma = rotation_deg or 0.0, translation or 0.0
    if not (np.isfinite(deg) and np.isfinite(sigma)) or deg < 0.0 or sigma < 0.0:
        raise SwarmposeError("noise levels must be finite numbers ≥ 0")
    ref = None if reference is None else reference_poses(graph, reference)
    noisy = add_isotropic_noise(graph, np.random.default_rng(seed), np.deg2rad(deg), sigma, ref, noise_weights)
    return noisy, f"rotation {deg:g}° and translation {sigma:g} per axis, seed {seed}"
