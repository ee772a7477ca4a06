"""Who decides the weight of each of an agent's measurements, and where a neighbour's decisions go.

A measurement's weight is decided by exactly one agent: an internal one by its owner, a
separator one by the agent that owns its end with the smaller pose id.  The decider sends the
weights of the separator measurements it decides with its state; the other agent of each
copies them, so the two copies of a separator measurement carry the same weight by construction.

A separator measurement is named on the wire by its pose ids ``(i, j)`` as stored and by its rank
among the measurements with the same ``(i, j)`` (a graph may measure a pair twice): both agents
hold every measurement of the pair in the same (the global) order, so the ranks agree.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from swarmpose.problem.local_graph import LocalGraph


def ranks(i: np.ndarray, j: np.ndarray) -> list[tuple[int, int, int]]:
    """``(i, j, rank)`` of every entry: the rank among the entries with the same pair, in order."""
    seen: Counter[tuple[int, int]] = Counter()
    keys = []
    for a, b in zip(i.tolist(), j.tolist(), strict=True):
        keys.append((a, b, seen[(a, b)]))
        seen[(a, b)] += 1
    return keys


class Ledger:
    """One agent's measurements split by decider (module docstring).

    ``gi``, ``gj``: global pose ids of every local measurement's ends; ``mine``: the agent decides
    it; ``trusted``: its weight stays 1 (odometry, consecutive pose ids, when trusted);
    ``sent[b]``: local indices of the separator measurements it decides with neighbour ``b``.
    """

    def __init__(self, local: LocalGraph, trust_odometry: bool) -> None:
        g, k = local.graph, local.k
        every = np.concatenate([local.poses, local.foreign])
        self.gi, self.gj = every[g.i], every[g.j]
        own_i, own_j = g.i < k, g.j < k
        self.mine = np.where(self.gi < self.gj, own_i, own_j)
        self.trusted = (np.abs(self.gi - self.gj) == 1) if trust_odometry else np.zeros(g.m, dtype=bool)
        owner_of = np.full(local.q, -1, dtype=np.int64)
        for b, received in local.receives.items():
            owner_of[local.foreign_slots(received)] = b
        foreign_end = np.where(own_i, g.j, g.i) - k
        peer = np.where(own_i & own_j, -1, owner_of[np.maximum(foreign_end, 0)])
        self.sent = {b: np.flatnonzero(self.mine & (peer == b)) for b in local.neighbours}
        self.separators = np.flatnonzero(self.mine & (peer >= 0))
        theirs = np.flatnonzero(~self.mine)
        self._slot = {key: int(m) for key, m in zip(ranks(self.gi[theirs], self.gj[theirs]), theirs, strict=True)}
        self.awaited = {b: bool(np.any(~self.mine & (peer == b))) for b in local.neighbours}

    def slots(self, wi: np.ndarray, wj: np.ndarray) -> np.ndarray:
        """Local indices of a neighbour's decided measurements ``wi → wj`` (in its order); −1 for
        those this agent does not hold (they join the sender to another agent)."""
        return np.array([self._slot.get(key, -1) for key in ranks(wi, wj)], dtype=np.int64)
