"""What one robot-trajectory agent knows of the pose graph: its poses and their incident measurements.

An agent owns several poses (the scenario's ``owner``).  Its :class:`LocalGraph` holds

* its poses (global ids, sorted) and its initial estimate of them;
* every measurement with at least one end among them — *internal* (both ends its own) or
  *separator* (the other end a *foreign* pose, owned by a neighbour agent) — re-indexed locally:
  own poses ``0..k−1`` in id order, then foreign poses ``k..k+q−1`` in id order;
* for every neighbour agent, the foreign poses it receives from it and the own poses it sends it
  (the neighbour's foreign poses among the agent's) — the content of its state messages.

It never holds the global graph: the sum of the local objectives over agents counts every
separator measurement twice and every internal one once, and no agent needs more than its own
rows.  The measurements must be the non-derived ones (:func:`measurement_graph`), so that the
team's cost is the file's SE-Sync cost f.  A separator measurement is stored by both agents it
joins; in the runtime the one that did not make it receives it at start-up (as the consensus
agents exchange their raw measurements).

The gauge.  The cost is invariant to a rigid motion of all poses, so the Gauss–Newton and
position phases leave it free: every block step is well posed anyway (the neighbours' poses are
held), and holding one pose would make every other agent learn its frame through the block
iteration, slowly: from the centralized chordal start, sphere2500 in 4 blocks reaches a 1e-6
cost gap in 65 Gauss–Seidel rounds with the gauge free and is still at 2e-4 after 1000 with
pose 0 held (``docs/distributed.md``).  Only the chordal relaxation needs an anchor (without one
its minimiser is X = 0): pose 0, held at its initial rotation by the agent that owns it — which
it knows from its own pose ids.  A team of one agent (no foreign poses) holds pose 0 in every
phase, which is the centralized problem (:func:`swarmpose.pgo.pipeline.anchor_of`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csgraph

from swarmpose.errors import SwarmposeError
from swarmpose.geometry import rotation
from swarmpose.problem.graph import PoseGraph, adjacency
from swarmpose.problem.scenario import Scenario

ANCHOR_POSE = 0


@dataclass(frozen=True)
class LocalGraph:
    """One agent's share of the pose graph (module docstring).

    ``graph`` has ``n = k + q`` local vertices; ``receives[a]``/``sends[a]`` are global pose ids
    (sorted) per neighbour agent ``a``.  ``anchored[v]`` (own poses) marks pose 0, the anchor.
    """

    agent: int
    poses: np.ndarray
    foreign: np.ndarray
    graph: PoseGraph
    anchored: np.ndarray
    initial_t: np.ndarray
    initial_R: np.ndarray
    receives: dict[int, np.ndarray]
    sends: dict[int, np.ndarray]

    @property
    def dimension(self) -> int:
        """2 or 3."""
        return self.graph.dimension

    @property
    def k(self) -> int:
        """Number of own poses."""
        return int(self.poses.size)

    @property
    def q(self) -> int:
        """Number of foreign (neighbours' separator) poses."""
        return int(self.foreign.size)

    @property
    def neighbours(self) -> list[int]:
        """Neighbour agents (sorted): those that own a pose joined to one of ours."""
        return sorted(self.receives)

    def free(self, anchor: bool) -> np.ndarray:
        """``(k + q,)`` mask of the local vertices this agent moves: its own poses, less pose 0 when
        ``anchor`` (the chordal relaxation) or when the agent is the whole team."""
        held = self.anchored if anchor or self.q == 0 else np.zeros(self.k, dtype=bool)
        return np.concatenate([~held, np.zeros(self.q, dtype=bool)])

    def foreign_slots(self, ids: np.ndarray) -> np.ndarray:
        """Positions in :attr:`foreign` of global pose ids (−1 for ids that are not foreign here)."""
        ids = np.asarray(ids, dtype=np.int64)
        if self.q == 0:
            return np.full(ids.shape, -1, dtype=np.int64)
        slot = np.minimum(np.searchsorted(self.foreign, ids), self.q - 1)
        return np.where(self.foreign[slot] == ids, slot, -1)

    def own_slots(self, ids: np.ndarray) -> np.ndarray:
        """Positions in :attr:`poses` of own global pose ids (raises for ids that are not own)."""
        ids = np.asarray(ids, dtype=np.int64)
        slot = np.searchsorted(self.poses, ids)
        if np.any(slot >= self.k) or np.any(self.poses[np.minimum(slot, self.k - 1)] != ids):
            raise SwarmposeError(f"agent {self.agent} does not own all of poses {ids.tolist()}")
        return slot


def measurement_graph(scenario: Scenario) -> PoseGraph:
    """The scenario's non-derived measurements (:mod:`swarmpose.problem.scenario`): f over them is the file's cost."""
    g = scenario.measurements
    if scenario.derived is None:
        return g
    keep = ~scenario.derived
    return PoseGraph(dimension=g.dimension, n=g.n, i=g.i[keep], j=g.j[keep], t=g.t[keep], R=g.R[keep],
                     kappa=g.kappa[keep], tau=g.tau[keep])


def owners(scenario: Scenario) -> np.ndarray:
    """Agent of every pose: the scenario's ``owner``, or pose k = agent k."""
    return np.arange(scenario.n, dtype=np.int64) if scenario.owner is None else scenario.owner.astype(np.int64)


def build_local_graph(graph: PoseGraph, owner: np.ndarray, agent: int, initial_t: np.ndarray,
                      initial_R: np.ndarray, ids: np.ndarray | None = None) -> LocalGraph:
    """Agent ``agent``'s :class:`LocalGraph` from the measurements, the owner of every pose and the
    initial estimate of every pose (only the agent's own rows are kept).  ``ids`` are the global pose
    ids of the graph's vertices, increasing (default: the vertex numbers; a per-agent file numbers
    only the poses it knows).

    Raises :class:`SwarmposeError` when the agent owns no pose, or when a group of its poses is
    joined to no foreign pose (its block system would be singular).
    """
    owner = np.asarray(owner, dtype=np.int64)
    mine = owner == agent
    poses = np.flatnonzero(mine)
    if poses.size == 0:
        raise SwarmposeError(f"agent {agent} owns no pose")
    incident = mine[graph.i] | mine[graph.j]
    gi, gj = graph.i[incident], graph.j[incident]
    ends = np.concatenate([gi, gj])
    foreign = np.unique(ends[~mine[ends]])
    k, q = poses.size, foreign.size
    index = np.full(graph.n, -1, dtype=np.int64)
    index[poses] = np.arange(k)
    index[foreign] = k + np.arange(q)
    local = PoseGraph(dimension=graph.dimension, n=k + q, i=index[gi], j=index[gj], t=graph.t[incident].copy(),
                      R=graph.R[incident].copy(), kappa=graph.kappa[incident].copy(), tau=graph.tau[incident].copy())
    # Separator pairs (own pose, foreign pose): what each neighbour agent sends and receives.
    cross = mine[gi] != mine[gj]
    own_end = np.where(mine[gi], gi, gj)[cross]
    other_end = np.where(mine[gi], gj, gi)[cross]
    peer = owner[other_end]
    gid = np.arange(graph.n) if ids is None else np.asarray(ids, dtype=np.int64)
    receives = {int(a): gid[np.unique(other_end[peer == a])] for a in np.unique(peer)}
    sends = {int(a): gid[np.unique(own_end[peer == a])] for a in np.unique(peer)}
    result = LocalGraph(agent=int(agent), poses=gid[poses], foreign=gid[foreign], graph=local,
                        anchored=gid[poses] == ANCHOR_POSE, initial_t=np.array(initial_t[poses], dtype=np.float64),
                        initial_R=np.array(initial_R[poses], dtype=np.float64), receives=receives, sends=sends)
    _check_constrained(result)
    return result


def _check_constrained(local: LocalGraph) -> None:
    """Every connected group of own poses must reach a vertex the Gauss–Newton and position phases
    hold (:meth:`LocalGraph.free`: a foreign pose, or the anchor in a team of one); otherwise its
    block system is singular — the team graph is disconnected."""
    g = local.graph
    _, label = csgraph.connected_components(adjacency(g.n, g.i, g.j), directed=False)
    reached = np.zeros(label.max() + 1, dtype=bool)
    reached[label[~local.free(anchor=False)]] = True
    loose = np.flatnonzero(~reached[label[: local.k]])
    if loose.size:
        raise SwarmposeError(f"agent {local.agent}: {loose.size} of its poses are joined to no other agent's pose "
                             "(the team graph is disconnected)")


def local_graph(scenario: Scenario, agent: int) -> LocalGraph:
    """Agent ``agent``'s :class:`LocalGraph` of a scenario: non-derived measurements, its owner map and
    initial estimate (``initial_x`` axis-angle / yaw → matrices)."""
    owner = owners(scenario)
    if agent not in set(owner.tolist()):
        raise SwarmposeError(f"{agent} is not an agent of scenario {scenario.name!r}")
    return build_local_graph(measurement_graph(scenario), owner, agent, scenario.initial_t,
                             rotation.exp(scenario.initial_x))
