"""The consensus update law of the consensus paper: dynamics (1) with inputs (3), (4) and (21).

One agent ``i`` holds its estimate ``(t̂_i, x̂_i)`` (``R̂_i = exp(x̂_i^)``), the latest estimates of
its neighbours, and its processed measurements (:class:`LocalMeasurements`, built once at
start-up by :func:`build_local` from its own raw measurements and its neighbours' raw
measurements of it).  One Euler step of (1) with step size ε is

* rotation, (1b)+(3b): ``x̂_i ← x̂_i + ε·L_{x̂_i}·ω_i``, ``ω_i = Σ_j (x̂_j − x̂_i − x̃'_ij)``, with the
  interaction matrix (2) as corrected in :func:`swarmpose.geometry.so3.interaction_matrix` (1 in 2-D);
* translation, law ``21`` (default): ``ν_i = Σ_j (t̂_j − t̂_i) + ½(R̂_j t̃_ji − R̂_i t̃_ij)``;
  law ``3a``: ``ν_i = Σ_j (t̂_j − t̂_i − R̂_i t̃'_ij)`` with ``t̃'_ij`` from (20);
  then ``t̂_i ← t̂_i + ε·ν_i``.

Modes: ``translation`` (paper case 1, law (4): x̂ is held at the true rotations, which the
caller puts in ``x`` at start, ``x̂_i = log(R_i)``), ``rotation`` (only (3b)), ``pose`` (both,
concurrently from the same state — Corollary 8).

Law (21) cancels its offsets pair by pair in the global frame for *any* rotation
estimates (``½(R̂_i t̃_ij − R̂_j t̃_ji)`` enters i with + and j with −), so the translation
offsets are minimally consistent at every instant; (3a) with (20) cancels only when
``R̂_j = R̂_i R̃'_ij``, which the axis-angle rotation consensus does not reach in general.

:class:`StackedMeasurements` is the same law for all agents at once (the synchronous
simulator and the observer use it); it is built from the very same per-agent data.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from typing import TYPE_CHECKING, Protocol

import numpy as np

from swarmpose.consensus.consistency import (
    BROKEN_EDGE_FACTOR,
    fuse,
    pairwise_rotation_vectors,
    pairwise_rotations,
    pairwise_translations,
)
from swarmpose.consensus.options import CONSISTENCY_OPTIONS, MODES, TRANSLATION_LAWS
from swarmpose.consensus.robust import PairwiseTest
from swarmpose.errors import SwarmposeError
from swarmpose.geometry import rotation, so3
from swarmpose.problem.graph import PoseGraph

if TYPE_CHECKING:
    import scipy.sparse as sp


class RawMeasurements(Protocol):
    """One agent's raw measurements: row k is its measurement of agent ``to[k]``.

    :class:`swarmpose.consensus.messages.MeasurementSet` and :class:`Bundle` have this shape;
    optional ``kappa``/``tau`` weights are read when present (default 1).
    """

    @property
    def to(self) -> np.ndarray: ...

    @property
    def t(self) -> np.ndarray: ...

    @property
    def R(self) -> np.ndarray: ...


@dataclass(frozen=True)
class Bundle:
    """A plain :class:`RawMeasurements` (with optional SE-Sync weights)."""

    to: np.ndarray
    t: np.ndarray
    R: np.ndarray
    kappa: np.ndarray | None = None
    tau: np.ndarray | None = None


@dataclass(frozen=True)
class LocalMeasurements:
    """Agent ``agent``'s processed measurements, one row per neighbour (sorted ids).

    * ``x_offset`` — ``x̃'_ij`` used by (3b): from (19) (``pairwise``/``broken-edge``) or
      ``log`` of the fused raw ``R̃_ij`` (``raw``);
    * ``t_mine`` / ``t_theirs`` — fused raw ``t̃_ij`` and the neighbour's fused ``t̃_ji``, used
      by law (21);
    * ``t_offset`` — ``t̃'_ij`` of (20) used by law (3a) (fused raw ``t̃_ij`` under ``raw``).
    """

    agent: int
    neighbours: np.ndarray
    x_offset: np.ndarray
    t_mine: np.ndarray
    t_theirs: np.ndarray
    t_offset: np.ndarray
    consistency: str = "pairwise"
    # neighbours whose edge the pairwise test dropped (:mod:`.robust`): they have no row above
    rejected: tuple[int, ...] = ()

    @property
    def degree(self) -> int:
        """Number of neighbours ``|N_i|``."""
        return int(self.neighbours.shape[0])

    @property
    def dimension(self) -> int:
        """2 or 3."""
        return int(self.t_mine.shape[1])


def _rows_to(meas: RawMeasurements, target: int | None = None) -> tuple[np.ndarray, ...]:
    to = np.asarray(meas.to, dtype=np.int64).reshape(-1)
    t = np.asarray(meas.t, dtype=np.float64)
    R = np.asarray(meas.R, dtype=np.float64)
    kappa = getattr(meas, "kappa", None)
    tau = getattr(meas, "tau", None)
    kappa = np.ones(len(to)) if kappa is None else np.asarray(kappa, dtype=np.float64)
    tau = np.ones(len(to)) if tau is None else np.asarray(tau, dtype=np.float64)
    if target is not None:
        keep = to == target
        to, t, R, kappa, tau = to[keep], t[keep], R[keep], kappa[keep], tau[keep]
    return to, t, R, kappa, tau


def build_local(
    agent: int,
    mine: RawMeasurements,
    theirs: Mapping[int, RawMeasurements],
    consistency: str = "pairwise",
    known_rotations: Mapping[int, np.ndarray] | None = None,
    robust: PairwiseTest | None = None,
) -> LocalMeasurements:
    """Process agent ``agent``'s measurements for the update law (one communication round).

    ``mine``: the agent's raw measurements of its neighbours (several per neighbour allowed).
    ``theirs[j]``: neighbour j's raw measurements (only those of ``agent`` are used), as
    received at start-up.  Repeated measurements of one directed pair are fused first
    (:func:`swarmpose.consensus.consistency.fuse`: weighted mean / chordal mean).

    ``consistency``: ``pairwise`` applies (19) to rotations and (20) to translations;
    ``raw`` uses the fused measurements as they are; ``broken-edge`` is ``pairwise`` and then,
    for agent 0 only, multiplies its offsets towards its lowest-id neighbour — the first
    edge of the graph, "agent 1's measurement of agent 2" in the paper's 1-based numbering
    (§VI) — by 1.025 (translation and rotation, +2.5 % in magnitude).  Its neighbour keeps
    the unmodified values, so the pair is no longer consistent.

    ``known_rotations`` (``translation`` mode): true rotations ``{id: R}`` of the agent and its
    neighbours; (20) then uses ``R_iᵀR_j`` instead of ``R̃'_ij``, which makes (20) and (21)
    give the same offsets.

    ``robust``: the pairwise-disagreement test (:class:`~.robust.PairwiseTest`); the edges it fails
    are dropped before any processing and listed in ``rejected`` (both agents of an edge decide
    alike: see :mod:`.robust`).  Without it, or when it drops nothing, the result is unchanged.
    """
    if consistency not in CONSISTENCY_OPTIONS:
        raise SwarmposeError(f"unknown consistency option {consistency!r}; expected one of "
                             f"{', '.join(CONSISTENCY_OPTIONS)}")
    to, t, R, kappa, tau = _rows_to(mine)
    if len(to) == 0:
        raise SwarmposeError(f"agent {agent} has no measurements")
    if np.any(to == agent):
        raise SwarmposeError(f"agent {agent} measures itself")
    neighbours, group = np.unique(to, return_inverse=True)
    t_mine, R_mine, _, _ = fuse(group.ravel(), t, R, kappa, tau, len(neighbours))
    t_theirs, R_theirs = _theirs(agent, neighbours, theirs, t_mine.shape[1])
    rejected, (neighbours, t_mine, R_mine, t_theirs, R_theirs) = _drop_wrong(
        robust, agent, neighbours, t_mine, R_mine, t_theirs, R_theirs)
    if consistency == "raw":
        x_offset = rotation.log(R_mine)
        t_offset = t_mine.copy()
    else:
        x_offset = pairwise_rotation_vectors(R_mine, R_theirs, neighbours > agent)
        if known_rotations is not None:
            Ri = np.asarray(known_rotations[agent], dtype=np.float64)
            rel = np.array([Ri.T @ np.asarray(known_rotations[j], dtype=np.float64)
                            for j in neighbours.tolist()]).reshape(len(neighbours), *Ri.shape)
        else:
            rel = pairwise_rotations(R_mine, R_theirs)
        t_offset = pairwise_translations(t_mine, t_theirs, rel)
    local = LocalMeasurements(agent=int(agent), neighbours=neighbours, x_offset=x_offset, t_mine=t_mine,
                              t_theirs=t_theirs, t_offset=t_offset, consistency=consistency, rejected=rejected)
    if consistency == "broken-edge" and agent == 0:
        local = break_measurement(local, int(neighbours[0]))
    return local


def _drop_wrong(robust: PairwiseTest | None, agent: int, neighbours: np.ndarray, *rows: np.ndarray,
                ) -> tuple[tuple[int, ...], tuple[np.ndarray, ...]]:
    """The neighbours whose edge fails ``robust`` and the per-neighbour arrays without them (all of
    them, unchanged, without a test or when it drops nothing).

    ``rows`` are ``t_mine, R_mine, t_theirs, R_theirs`` (fused), in the agent's neighbour order."""
    if robust is None:
        return (), (neighbours, *rows)
    wrong = robust.wrong(agent, neighbours, *rows)
    if not wrong.any():
        return (), (neighbours, *rows)
    keep = ~wrong
    return tuple(neighbours[wrong].tolist()), (neighbours[keep], *(r[keep] for r in rows))


def _theirs(agent: int, neighbours: np.ndarray, theirs: Mapping[int, RawMeasurements],
            d: int) -> tuple[np.ndarray, np.ndarray]:
    """Each neighbour's measurements of ``agent``, fused into one per neighbour: ``t (k, d)``, ``R (k, d, d)``."""
    t_theirs = np.zeros((len(neighbours), d))
    R_theirs = np.zeros((len(neighbours), d, d))
    for row, j in enumerate(neighbours.tolist()):
        if j not in theirs:
            raise SwarmposeError(f"agent {agent} has no measurements from neighbour {j}")
        _, tj, Rj, kj, uj = _rows_to(theirs[j], agent)
        if len(tj) == 0:
            raise SwarmposeError(f"neighbour {j} has no measurement of agent {agent}; every edge needs both directions")
        if tj.shape[1] != d:
            raise SwarmposeError(f"neighbour {j} sent {tj.shape[1]}-D measurements, agent {agent} is {d}-D")
        ft, fR, _, _ = fuse(np.zeros(len(tj), dtype=np.int64), tj, Rj, kj, uj, 1)
        t_theirs[row], R_theirs[row] = ft[0], fR[0]
    return t_theirs, R_theirs


def break_measurement(local: LocalMeasurements, neighbour: int,
                      factor: float = BROKEN_EDGE_FACTOR) -> LocalMeasurements:
    """Scale the agent's own processed measurement of ``neighbour`` (rotation and translation)."""
    rows = np.flatnonzero(local.neighbours == neighbour)
    if len(rows) != 1:
        raise SwarmposeError(f"agent {local.agent} has no neighbour {neighbour}")
    x, tm, to = local.x_offset.copy(), local.t_mine.copy(), local.t_offset.copy()
    x[rows] *= factor
    tm[rows] *= factor
    to[rows] *= factor
    return replace(local, x_offset=x, t_mine=tm, t_offset=to)


def check_choice(mode: str, law: str) -> None:
    """Raise :class:`SwarmposeError` for an unknown mode or translation law."""
    if mode not in MODES:
        raise SwarmposeError(f"unknown mode {mode!r}; expected one of {', '.join(MODES)}")
    if law not in TRANSLATION_LAWS:
        raise SwarmposeError(f"unknown translation law {law!r}; expected one of {', '.join(TRANSLATION_LAWS)}")


def rotate(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R_k v_k`` for stacks ``(k, d, d)`` and ``(k, d)`` (columns summed explicitly: faster than einsum)."""
    out = R[..., :, 0] * v[..., 0:1]
    for c in range(1, v.shape[-1]):
        out = out + R[..., :, c] * v[..., c : c + 1]
    return out


def _apply_interaction(x: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """``L_x·ω`` in 3-D; the identity in 2-D (Remark 1: yaw dynamics are linear)."""
    if x.shape[-1] == 3:
        return np.einsum("...ab,...b->...a", so3.interaction_matrix(x), omega)
    return omega


def velocities(
    local: LocalMeasurements, t_i: np.ndarray, x_i: np.ndarray, t_nb: np.ndarray, x_nb: np.ndarray,
    mode: str = "pose", law: str = "21",
) -> tuple[np.ndarray, np.ndarray]:
    """Right-hand side ``(ṫ̂_i, ẋ̂_i)`` of (1) for one agent; the part a mode holds fixed is zero.

    ``t_nb``/``x_nb``: latest neighbour estimates, rows aligned with ``local.neighbours``.
    """
    check_choice(mode, law)
    t_i = np.asarray(t_i, dtype=np.float64)
    x_i = np.asarray(x_i, dtype=np.float64)
    t_nb = np.asarray(t_nb, dtype=np.float64).reshape(local.degree, -1)
    x_nb = np.asarray(x_nb, dtype=np.float64).reshape(local.degree, -1)
    t_dot = np.zeros_like(t_i)
    x_dot = np.zeros_like(x_i)
    if mode != "rotation":
        R_i = rotation.exp(x_i)
        if law == "21":
            theirs = rotate(rotation.exp(x_nb), local.t_theirs).sum(axis=0)
            t_dot = (t_nb - t_i).sum(axis=0) + 0.5 * (theirs - R_i @ local.t_mine.sum(axis=0))
        else:
            t_dot = (t_nb - t_i).sum(axis=0) - R_i @ local.t_offset.sum(axis=0)
    if mode != "translation":
        omega = (x_nb - x_i - local.x_offset).sum(axis=0)
        x_dot = _apply_interaction(x_i, omega)
    return t_dot, x_dot


def step(
    local: LocalMeasurements, t_i: np.ndarray, x_i: np.ndarray, t_nb: np.ndarray, x_nb: np.ndarray,
    eps: float, mode: str = "pose", law: str = "21",
) -> tuple[np.ndarray, np.ndarray]:
    """One Euler step of (1): ``(t̂_i + ε·ṫ̂_i, x̂_i + ε·ẋ̂_i)`` — what an agent runs every iteration."""
    t_dot, x_dot = velocities(local, t_i, x_i, t_nb, x_nb, mode, law)
    return np.asarray(t_i, dtype=np.float64) + eps * t_dot, np.asarray(x_i, dtype=np.float64) + eps * x_dot


def step_size(max_degree: int) -> float:
    """Default Euler step ``ε = 1/(2·d_max)``, safe for synchronous and asynchronous updates.

    * Synchronous: Euler on ``ṫ = −(L⊗I)t − δ`` is stable iff ``ε < 2/λmax``; since
      ``λmax ≤ 2·d_max`` (Gershgorin), ``ε·λmax ≤ 1``: every mode factor ``1 − ελ`` lies in
      ``[0, 1)`` — no oscillation, a margin of 2 to the bound.
    * Asynchronous: one agent's update is ``t̂_i ← (1 − ε d_i)·t̂_i + ε Σ_j t̂_j − ε δ_i``, a convex
      combination of its own and (possibly stale) neighbour values with self-weight
      ``1 − ε d_i ≥ ½``.  Nonnegative weights with self-weight bounded away from 0 is the
      condition under which asynchronous consensus with bounded delays converges
      (Tsitsiklis–Bertsekas–Athans 1986; Blondel et al. 2005); ``ε ≤ 1/d_max`` would be the
      edge of it, the factor ½ keeps the margin.
    * Rotation (3-D): ``L_x`` is normal with eigenvalues 1 and ``(θ/2)cot(θ/2) ± iθ/2``, of
      modulus ≤ ``(θ/2)/sin(θ/2)`` ≤ π/2 and argument ≤ θ/2, so the linearised step factor
      ``|1 − εμ|`` stays below 1 while ``(θ/2)/sin(θ/2) < 2cos(θ/2)``, i.e. for every ‖x̂_i‖
      up to ≈ 1.9 rad even on a worst-case (bipartite, λmax = 2d_max) graph, and further
      in practice where λmax < 2d_max.

    A uniform ε (rather than a per-agent ``1/(2d_i)``) keeps ``1ᵀ t`` invariant, which the
    Theorem 3 point relies on; ``d_max`` is one number every agent can be given with the
    scenario or learn by a max-consensus round at start-up.
    """
    if max_degree < 1:
        raise SwarmposeError("the step-size rule needs at least one neighbour")
    return 1.0 / (2.0 * max_degree)


@dataclass(frozen=True)
class StackedMeasurements:
    """Every agent's :class:`LocalMeasurements` as rows ``r = (agent[r] → neighbour[r])``.

    Row order is agent by agent, each agent's rows in its own neighbour order, so the
    vectorised law below sums exactly the terms :func:`velocities` sums.
    """

    n: int
    agent: np.ndarray
    neighbour: np.ndarray
    x_offset: np.ndarray
    t_mine: np.ndarray
    t_theirs: np.ndarray
    t_offset: np.ndarray

    @property
    def dimension(self) -> int:
        return int(self.t_mine.shape[1])

    @property
    def degrees(self) -> np.ndarray:
        return np.bincount(self.agent, minlength=self.n)

    @property
    def edges(self) -> np.ndarray:
        """Undirected edges ``(i, j)``, ``i < j``, each once."""
        keep = self.agent < self.neighbour
        return np.stack([self.agent[keep], self.neighbour[keep]], axis=1)

    @cached_property
    def _S(self) -> sp.csr_matrix:
        """Row-to-agent summation matrix (n × rows): ``S @ rows`` sums each agent's rows."""
        import scipy.sparse as sp  # the stacked law only (simulator, observer): an agent never loads scipy

        m = len(self.agent)
        return sp.csr_matrix((np.ones(m), (self.agent, np.arange(m))), shape=(self.n, m))

    @cached_property
    def _minus_laplacian(self) -> sp.csr_matrix:
        """``−L`` of the neighbour structure: ``(−L t)_i = Σ_j (t_j − t_i)``."""
        import scipy.sparse as sp

        m = len(self.agent)
        A = sp.csr_matrix((np.ones(m), (self.agent, self.neighbour)), shape=(self.n, self.n))
        return (A - sp.diags(self.degrees.astype(np.float64))).tocsr()

    @cached_property
    def _sums(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-agent ``Σ_j t̃_ij`` and ``Σ_j t̃'_ij`` (constant, so ``R̂_i`` is applied once per agent)."""
        return np.asarray(self._S @ self.t_mine), np.asarray(self._S @ self.t_offset)

    def rotation_offsets(self) -> np.ndarray:
        """``δ_x,i = Σ_j x̃'_ij`` (n, r): the constant offsets of the rotation system (12)."""
        return np.asarray(self._S @ self.x_offset)

    def translation_offsets(self, x: np.ndarray, law: str = "21") -> np.ndarray:
        """``δ_t`` (n, d) of (17) at rotation estimates ``x``, so that ``ṫ = −(L⊗I)t − δ_t``.

        Law (21): ``δ_i = ½Σ_j (R̂_i t̃_ij − R̂_j t̃_ji)``; law (3a): ``δ_i = Σ_j R̂_i t̃'_ij``.
        """
        R = rotation.exp(np.asarray(x, dtype=np.float64))
        mine, offset = self._sums
        if law == "21":
            return 0.5 * (rotate(R, mine) - np.asarray(self._S @ rotate(R[self.neighbour], self.t_theirs)))
        return rotate(R, offset)

    def velocities(self, t: np.ndarray, x: np.ndarray, mode: str = "pose",
                   law: str = "21") -> tuple[np.ndarray, np.ndarray]:
        """:func:`velocities` of every agent at once, from the same state (synchronous)."""
        check_choice(mode, law)
        t_dot = np.zeros_like(t)
        x_dot = np.zeros_like(x)
        if mode != "rotation":
            t_dot = np.asarray(self._minus_laplacian @ t) - self.translation_offsets(x, law)
        if mode != "translation":
            omega = np.asarray(self._minus_laplacian @ x) - self.rotation_offsets()
            x_dot = _apply_interaction(x, omega)
        return t_dot, x_dot

    def step(self, t: np.ndarray, x: np.ndarray, eps: float, mode: str = "pose",
             law: str = "21") -> tuple[np.ndarray, np.ndarray]:
        """One synchronous Euler step of every agent."""
        t_dot, x_dot = self.velocities(t, x, mode, law)
        return t + eps * t_dot, x + eps * x_dot

    def processed_graph(self) -> PoseGraph:
        """The processed measurements ``(t̃'_ij, exp(x̃'_ij))`` as a graph, for the consistency checks."""
        m = len(self.agent)
        return PoseGraph(dimension=self.dimension, n=self.n, i=self.agent.copy(), j=self.neighbour.copy(),
                         t=self.t_offset.copy(), R=rotation.exp(self.x_offset), kappa=np.ones(m), tau=np.ones(m))


def stack(locals_: Sequence[LocalMeasurements], n: int | None = None) -> StackedMeasurements:
    """Concatenate per-agent data (any order of agents) into :class:`StackedMeasurements`."""
    ordered = sorted(locals_, key=lambda loc: loc.agent)
    n = (ordered[-1].agent + 1) if n is None else n
    return StackedMeasurements(
        n=n,
        agent=np.concatenate([np.full(loc.degree, loc.agent, dtype=np.int64) for loc in ordered]),
        neighbour=np.concatenate([loc.neighbours for loc in ordered]).astype(np.int64),
        x_offset=np.concatenate([loc.x_offset for loc in ordered]),
        t_mine=np.concatenate([loc.t_mine for loc in ordered]),
        t_theirs=np.concatenate([loc.t_theirs for loc in ordered]),
        t_offset=np.concatenate([loc.t_offset for loc in ordered]),
    )


def locals_from_graph(
    graph: PoseGraph, consistency: str = "pairwise", known_R: np.ndarray | None = None,
    robust: PairwiseTest | None = None,
) -> list[LocalMeasurements]:
    """Every agent's :func:`build_local` from a whole measurement graph (pose k = agent k).

    This is exactly what the agents compute from their messages: agent i gets its own rows
    of ``graph`` and, from each neighbour j, j's rows.  ``known_R`` (n, d, d): true rotations
    for ``translation`` mode; ``robust``: the pairwise test every agent applies.
    """
    order = np.argsort(graph.i, kind="stable")
    starts = np.searchsorted(graph.i[order], np.arange(graph.n + 1))
    rows = [order[starts[v]:starts[v + 1]] for v in range(graph.n)]
    bundles = [Bundle(to=graph.j[r], t=graph.t[r], R=graph.R[r], kappa=graph.kappa[r], tau=graph.tau[r]) for r in rows]
    out = []
    for v in range(graph.n):
        nbrs = np.unique(bundles[v].to).tolist()
        known = None
        if known_R is not None:
            known = {v: known_R[v], **{j: known_R[j] for j in nbrs}}
        out.append(build_local(v, bundles[v], {j: bundles[j] for j in nbrs}, consistency, known, robust))
    return out
