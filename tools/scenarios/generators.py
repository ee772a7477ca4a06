"""Seeded scenario generators: ``paper-ring``, ``grid``, ``random-geometric``, ``from-g2o``.

Every generator draws from one ``numpy.random.Generator(seed)`` in a fixed order, so a
seed reproduces a scenario exactly.  Noise model (both papers): each direction of each
edge is measured independently, ``t̃_ij = R_iᵀ(t_j − t_i) + N(0, σ_t²·I)`` and
``R̃_ij = R_iᵀR_j·exp(ε^)`` with ``ε ~ N(0, σ_r²·I)``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from swarmpose.errors import SwarmposeError
from swarmpose.geometry import pose, rotation, so2, so3
from swarmpose.problem.graph import PoseGraph, components
from swarmpose.problem.scenario import Scenario
from swarmpose.tools.evaluation.truth import truth_for_graph
from swarmpose.tools.formats.g2o import read_g2o

# Consensus paper §VI: translation covariance 0.1·I m², rotation covariance 10·I deg².
PAPER_NOISE_T = math.sqrt(0.1)
PAPER_NOISE_R_DEG = math.sqrt(10.0)
RING_RADIUS = 2.0
MAX_REGENERATIONS = 1000


def _orientations(rng: np.random.Generator, n: int, dimension: int, spread_deg: float | None) -> np.ndarray:
    """Uniform orientations, or within ``spread_deg`` of the identity (uniform axis and angle)."""
    if dimension == 2:
        if spread_deg is None:
            return so2.random_rotations(rng, n)
        return so2.exp(rng.uniform(-1.0, 1.0, n) * math.radians(spread_deg))
    if spread_deg is None:
        return so3.random_rotations(rng, n)
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return so3.exp(axes * rng.uniform(0.0, math.radians(spread_deg), (n, 1)))


def _initial_estimates(rng: np.random.Generator, n: int, dimension: int) -> tuple[np.ndarray, np.ndarray]:
    """§VI initialisation: t ~ U[−1, 1]^d, ‖x‖ ~ U[0, π] about a uniformly random axis."""
    t = rng.uniform(-1.0, 1.0, (n, dimension))
    if dimension == 2:
        return t, rng.uniform(-math.pi, math.pi, (n, 1))
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return t, axes * rng.uniform(0.0, math.pi, (n, 1))


def _measure(
    rng: np.random.Generator, t: np.ndarray, R: np.ndarray, edges: np.ndarray, noise_t: float, noise_r_deg: float
) -> PoseGraph:
    """Both directions of every edge, measured independently with the noise model above."""
    d = t.shape[1]
    i = np.concatenate([edges[:, 0], edges[:, 1]])
    j = np.concatenate([edges[:, 1], edges[:, 0]])
    order = np.lexsort((j, i))
    i, j = i[order], j[order]
    rel_t, rel_R = pose.relative(t[i], R[i], t[j], R[j])
    m = len(i)
    rel_t = rel_t + rng.normal(0.0, noise_t, (m, d))
    rel_R = rel_R @ rotation.isotropic_noise(rng, d, math.radians(noise_r_deg), m)
    return PoseGraph(dimension=d, n=len(t), i=i, j=j, t=rel_t, R=rel_R, kappa=np.ones(m), tau=np.ones(m))


def _assemble(
    name: str, seed: int, rng: np.random.Generator, t: np.ndarray, R: np.ndarray, edges: np.ndarray,
    noise_t: float, noise_r_deg: float, parameters: dict,
) -> Scenario:
    n, d = t.shape
    graph = _measure(rng, t, R, edges, noise_t, noise_r_deg)
    init_t, init_x = _initial_estimates(rng, n, d)
    return Scenario(
        name=name,
        seed=seed,
        dimension=d,
        measurements=graph,
        edges=edges,
        initial_t=init_t,
        initial_x=init_x,
        truth_t=t,
        truth_R=R,
        noise={"t_std_m": noise_t, "r_std_deg": noise_r_deg, "model": "gaussian-t, isotropic-tangent-gaussian-R"},
        parameters=parameters,
    )


def paper_ring(
    agents: int = 5, seed: int = 0, noise_t: float = PAPER_NOISE_T, noise_r_deg: float = PAPER_NOISE_R_DEG,
    dimension: int = 3, spread_deg: float | None = None,
) -> Scenario:
    """The consensus paper's §VI set-up: agents on a circle, ring graph, random orientations."""
    if agents < 3:
        raise SwarmposeError("paper-ring needs at least 3 agents")
    rng = np.random.default_rng(seed)
    phi = 2.0 * math.pi * np.arange(agents) / agents
    t = np.zeros((agents, dimension))
    t[:, 0], t[:, 1] = RING_RADIUS * np.cos(phi), RING_RADIUS * np.sin(phi)
    R = _orientations(rng, agents, dimension, spread_deg)
    k = np.arange(agents)
    edges = np.sort(np.stack([k, (k + 1) % agents], axis=1), axis=1)
    edges = edges[np.lexsort((edges[:, 1], edges[:, 0]))]
    return _assemble(f"paper-ring-{agents}", seed, rng, t, R, edges, noise_t, noise_r_deg,
                     {"generator": "paper-ring", "radius_m": RING_RADIUS, "spread_deg": spread_deg})


def grid(
    width: int, height: int, seed: int = 0, noise_t: float = PAPER_NOISE_T, noise_r_deg: float = PAPER_NOISE_R_DEG,
    spacing: float = 1.0, dimension: int = 3, spread_deg: float | None = None,
) -> Scenario:
    """``width × height`` agents on a planar lattice, 4-neighbour edges."""
    if width * height < 2:
        raise SwarmposeError("grid needs at least 2 agents")
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.arange(width), np.arange(height), indexing="xy")
    n = width * height
    t = np.zeros((n, dimension))
    t[:, 0], t[:, 1] = spacing * gx.ravel(), spacing * gy.ravel()
    R = _orientations(rng, n, dimension, spread_deg)
    idx = np.arange(n).reshape(height, width)
    horizontal = np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], axis=1)
    vertical = np.stack([idx[:-1, :].ravel(), idx[1:, :].ravel()], axis=1)
    edges = np.concatenate([horizontal, vertical])
    edges = edges[np.lexsort((edges[:, 1], edges[:, 0]))]
    return _assemble(f"grid-{width}x{height}", seed, rng, t, R, edges, noise_t, noise_r_deg,
                     {"generator": "grid", "width": width, "height": height, "spacing_m": spacing,
                      "spread_deg": spread_deg})


def random_geometric(
    agents: int, seed: int = 0, noise_t: float = PAPER_NOISE_T, noise_r_deg: float = PAPER_NOISE_R_DEG,
    radius: float | None = None, box: float | None = None, dimension: int = 3, spread_deg: float | None = None,
) -> Scenario:
    """``agents`` uniform in a box (side ``agents^(1/d)`` m: unit density), joined within ``radius``.

    The default radius gives about 12 neighbours away from the walls (about 8 on average,
    walls included), enough for a connected draw within a few tries up to n ≈ 1000.
    Positions are redrawn (from the same generator) until the graph is connected.
    """
    if agents < 2:
        raise SwarmposeError("random-geometric needs at least 2 agents")
    rng = np.random.default_rng(seed)
    box = agents ** (1.0 / dimension) if box is None else box
    if radius is None:
        ball = 4.0 / 3.0 * math.pi if dimension == 3 else math.pi
        radius = (12.0 / ball) ** (1.0 / dimension)
    for _ in range(MAX_REGENERATIONS):
        t = rng.uniform(0.0, box, (agents, dimension))
        pairs = cKDTree(t).query_pairs(radius, output_type="ndarray")
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
        a, b = pairs[:, 0], pairs[:, 1]
        if len(components(agents, a, b)) == 1:
            break
    else:
        raise SwarmposeError(f"no connected random-geometric graph after {MAX_REGENERATIONS} draws; raise --radius")
    edges = np.stack([a, b], axis=1)
    R = _orientations(rng, agents, dimension, spread_deg)
    return _assemble(f"random-geometric-{agents}", seed, rng, t, R, edges, noise_t, noise_r_deg,
                     {"generator": "random-geometric", "radius_m": radius, "box_m": box, "spread_deg": spread_deg})


def from_g2o(path: str | Path, agents: int | None = None, seed: int = 0, truth: str | Path | None = None) -> Scenario:
    """A scenario from a g2o file's measurements and VERTEX guess, with the ground truth of the
    ``truth`` file (TUM or KITTI trajectory: :func:`~swarmpose.tools.evaluation.truth.truth_for_graph`).

    One agent per vertex by default; with ``agents = K`` the vertices are split into K
    contiguous blocks (robot trajectories) recorded in ``owner``.  Where the file measures
    only one direction of a pair, every measurement of it also gets its exact inverse as
    the reverse measurement, flagged ``derived`` (cost functions skip derived ones); the
    SE-Sync weights κ, τ carry over unchanged, being isotropic.
    """
    g = read_g2o(path)
    g.check_connected(str(path))
    if agents is not None and not 1 <= agents <= g.n:
        raise SwarmposeError(f"--agents must be in [1, {g.n}], got {agents}")
    pairs = set(zip(g.i.tolist(), g.j.tolist(), strict=True))
    one_way = np.array([(b, a) not in pairs for a, b in zip(g.i.tolist(), g.j.tolist(), strict=True)], dtype=bool)
    inv_t, inv_R = pose.inverse(g.t[one_way], g.R[one_way])
    i = np.concatenate([g.i, g.j[one_way]])
    j = np.concatenate([g.j, g.i[one_way]])
    derived = np.concatenate([np.zeros(g.m, dtype=bool), np.ones(int(one_way.sum()), dtype=bool)])
    graph = PoseGraph(
        dimension=g.dimension, n=g.n, i=i, j=j,
        t=np.concatenate([g.t, inv_t]), R=np.concatenate([g.R, inv_R]),
        kappa=np.concatenate([g.kappa, g.kappa[one_way]]), tau=np.concatenate([g.tau, g.tau[one_way]]),
    )
    und = np.unique(np.sort(np.stack([g.i, g.j], axis=1), axis=1), axis=0)
    if g.initial_t is not None and g.initial_R is not None:
        init_t = g.initial_t
        init_x = rotation.log(g.initial_R)
    else:
        init_t = np.zeros((g.n, g.dimension))
        init_x = np.zeros((g.n, rotation.rotation_dim(g.dimension)))
    owner = None if agents is None else (np.arange(g.n) * agents // g.n).astype(np.int64)
    known = None if truth is None else truth_for_graph(truth, g)
    return Scenario(
        name=Path(path).stem + (f"-{agents}agents" if agents else ""),
        seed=seed,
        dimension=g.dimension,
        measurements=graph,
        edges=und,
        initial_t=init_t,
        initial_x=init_x.reshape(g.n, -1),
        owner=owner,
        derived=derived if derived.any() else None,
        truth_t=None if known is None else known.t,
        truth_R=None if known is None else known.R,
        parameters={"generator": "from-g2o", "source": Path(path).name, "agents": agents,
                    **({} if truth is None else {"truth": Path(truth).name})},
    )
