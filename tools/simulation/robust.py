"""The robust (``--robust gnc-tls``) gauss-newton team's weights, read from its agents, and its report keys.

Each measurement's weight is the one its deciding agent holds
(:class:`~swarmpose.gauss_newton.robust.ledger.Ledger`); the report also checks that the other agent
of every separator measurement holds the same value, and compares the rejected set with the
centralized GNC-TLS (:func:`swarmpose.pgo.robust.solve_robust`) on the same measurements.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from swarmpose.gauss_newton.robust.agent import RobustBlockAgent
from swarmpose.gauss_newton.robust.ledger import ranks
from swarmpose.pgo.robust import GNC_TLS, REJECT_BELOW, RobustSolution
from swarmpose.problem.graph import PoseGraph


def _rows(graph: PoseGraph) -> dict[tuple[int, int, int], int]:
    """Measurement index of every ``(i, j, rank)`` (:mod:`swarmpose.gauss_newton.robust.ledger`)."""
    return {key: k for k, key in enumerate(ranks(graph.i, graph.j))}


def team_weights(graph: PoseGraph, agents: Sequence[RobustBlockAgent]) -> np.ndarray:
    """``(m,)``: every measurement's weight as its deciding agent holds it (NaN if none decides it)."""
    rows = _rows(graph)
    w = np.full(graph.m, np.nan)
    for agent in agents:
        mine = np.flatnonzero(agent.ledger.mine)
        keys = ranks(agent.ledger.gi[mine], agent.ledger.gj[mine])
        w[[rows[key] for key in keys]] = agent.w[mine]
    return w


def copies_agree(graph: PoseGraph, agents: Sequence[RobustBlockAgent]) -> bool:
    """Whether every agent's copy of every measurement it holds has its decider's weight."""
    rows, w = _rows(graph), team_weights(graph, agents)
    for agent in agents:
        keys = ranks(agent.ledger.gi, agent.ledger.gj)
        if not np.array_equal(agent.w, w[[rows[key] for key in keys]]):
            return False
    return True


def rejected_entries(graph: PoseGraph, w: np.ndarray, rejected: np.ndarray) -> list[dict[str, Any]]:
    """``[{"from", "to", "weight"}]`` (pose ids) of measurements ``rejected``."""
    return [{"from": int(graph.i[k]), "to": int(graph.j[k]), "weight": float(w[k])} for k in rejected]


def robust_keys(graph: PoseGraph, agents: Sequence[RobustBlockAgent], central: RobustSolution) -> dict[str, Any]:
    """The robust report keys: ``rejected``, ``weights`` (measurement order), ``robust`` (the team's
    GNC state, c̄², whether the copies agree) and the centralized ``rejected_centralized``."""
    w = team_weights(graph, agents)
    rejected = np.flatnonzero(w < REJECT_BELOW[GNC_TLS])
    first = agents[0]
    return {
        "robust": {"loss": GNC_TLS, "threshold": first.c2, "trust_odometry": first.options.trust_odometry,
                   "stage": min(a.stage for a in agents), "updates": first.updates, "mu": first.mu,
                   "done": all(a.done for a in agents), "weights_symmetric": copies_agree(graph, agents),
                   "same_rejected_as_centralized": bool(np.array_equal(rejected, central.rejected))},
        "rejected": rejected_entries(graph, w, rejected),
        "weights": w.tolist(),
        "rejected_centralized": rejected_entries(graph, central.weights, central.rejected),
    }
