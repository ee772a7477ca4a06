"""Noisy variants of a pose graph for the paper's experiments (§VIII-B and Appendix I).

* :func:`scale_noise` — (58)/(59): relative to a reference solution (R_i, p_i), each measurement's
  noise is multiplied by η, keeping the shape of the noise histograms: ``t̃' = t̄ + η(t̃ − t̄)``
  with ``t̄ = R_iᵀ(p_j − p_i)``, and ``R̃' = R̄·exp(η·θ·a)`` where ``R̄ = R_iᵀR_j`` and
  ``exp(θ·a) = R̄ᵀR̃`` is the rotation noise (right factor, as in (1)).
* :func:`add_isotropic_noise` — isotropic rotation noise of random axis (wrapped normal, the
  Langevin-like distribution of :func:`swarmpose.geometry.so3.isotropic_noise`) and Gaussian translation noise,
  on the reference's noise-free measurements or on the file's own.  With weights set from the
  noise, ``τ = 1/σ²`` and ``κ = 1/(2σ_R²)``, f is twice the negative log-likelihood
  (``‖R − R'‖²_F ≈ 2θ²``), the ML weighting of Appendix I.

Both return a new :class:`PoseGraph` whose VERTEX guess chains the new measurements along a
spanning tree (consecutive ids first, i.e. the odometry when there is one), as in the datasets.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from swarmpose.errors import SwarmposeError
from swarmpose.geometry import rotation
from swarmpose.geometry.pose import relative
from swarmpose.problem.graph import PoseGraph, isotropic_information


def _noise_free(graph: PoseGraph, t_ref: np.ndarray, R_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The measurements the reference poses would give: ``(R_iᵀ(p_j − p_i), R_iᵀR_j)``."""
    return relative(t_ref[graph.i], R_ref[graph.i], t_ref[graph.j], R_ref[graph.j])


def scale_noise(graph: PoseGraph, t_ref: np.ndarray, R_ref: np.ndarray, eta: float) -> PoseGraph:
    """(58)/(59): the measurement noise relative to ``(t_ref, R_ref)`` scaled by ``eta``."""
    t_bar, R_bar = _noise_free(graph, t_ref, R_ref)
    noise = np.swapaxes(R_bar, 1, 2) @ graph.R
    scaled = rotation.exp(eta * rotation.log(noise))
    return _with_measurements(graph, t_bar + eta * (graph.t - t_bar), R_bar @ scaled)


def add_isotropic_noise(
    graph: PoseGraph,
    rng: np.random.Generator,
    rotation_std: float,
    translation_std: float,
    reference: tuple[np.ndarray, np.ndarray] | None = None,
    set_weights: bool = True,
) -> PoseGraph:
    """Noise of per-axis std ``rotation_std`` (rad) and ``translation_std`` on each measurement.

    ``reference`` = ``(t, R)``: start from its noise-free measurements; ``None``: from the file's.
    ``set_weights``: information from the noise levels (module docstring), else kept.
    """
    if set_weights and (rotation_std <= 0.0 or translation_std <= 0.0):
        raise SwarmposeError("weights from the noise levels need both noise levels > 0 (or keep the information)")
    d, m = graph.dimension, graph.m
    t_base, R_base = (graph.t, graph.R) if reference is None else _noise_free(graph, *reference)
    R_new = R_base @ rotation.isotropic_noise(rng, d, rotation_std, m)
    t_new = t_base + rng.normal(0.0, translation_std, size=(m, d))
    noisy = _with_measurements(graph, t_new, R_new)
    if not set_weights:
        return noisy
    tau = np.full(m, 1.0 / translation_std**2)
    kappa = np.full(m, 1.0 / (2.0 * rotation_std**2))
    return replace(noisy, kappa=kappa, tau=tau, information=isotropic_information(d, kappa, tau))


def _with_measurements(graph: PoseGraph, t: np.ndarray, R: np.ndarray) -> PoseGraph:
    """``graph`` with new measurements and the VERTEX guess chained from them."""
    noisy = replace(graph, t=np.ascontiguousarray(t), R=np.ascontiguousarray(R))
    t0, R0 = chain(noisy)
    return replace(noisy, initial_t=t0, initial_R=R0)


def chain(graph: PoseGraph) -> tuple[np.ndarray, np.ndarray]:
    """Poses composed from pose 0 along a spanning tree of the measurements.

    Consecutive ids (odometry) are preferred; pose 0 keeps its VERTEX value (identity without
    one).  A loop over the n poses in breadth-first order — a one-off, not a solver step.
    """
    graph.check_connected()
    n, d = graph.n, graph.dimension
    lo, hi = np.minimum(graph.i, graph.j), np.maximum(graph.i, graph.j)
    pairs, first = np.unique(lo * n + hi, return_index=True)
    cost = np.where(hi[first] - lo[first] == 1, 1.0, 2.0)
    tree = csgraph.minimum_spanning_tree(sp.csr_matrix((cost, (lo[first], hi[first])), shape=(n, n)))
    order, parent = csgraph.breadth_first_order(tree, 0, directed=False)
    edge_of = dict(zip(pairs.tolist(), first.tolist(), strict=True))
    t = np.zeros((n, d))
    R = np.broadcast_to(np.eye(d), (n, d, d)).copy()
    if graph.initial_R is not None and graph.initial_t is not None:
        t[0], R[0] = graph.initial_t[0], graph.initial_R[0]
    for v in order[1:]:
        p = parent[v]
        k = edge_of[min(p, v) * n + max(p, v)]
        if graph.i[k] == p:
            R[v] = R[p] @ graph.R[k]
            t[v] = t[p] + R[p] @ graph.t[k]
        else:
            R[v] = R[p] @ graph.R[k].T
            t[v] = t[p] - R[v] @ graph.t[k]
    return t, R
