"""What one agent knows: its own raw measurements and initial estimate, nothing global.

An agent process is built from a :class:`LocalProblem`, taken either from a whole
scenario (:func:`local_problem`) or from a per-agent file (``scenario split``), so an agent
on another machine needs no global file.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.problem.scenario import Scenario


@dataclass(frozen=True)
class LocalProblem:
    """Agent ``agent``'s view: neighbours, its measurements of them, its start and (opt.) true rotation.

    ``to``/``t``/``R`` are the agent's raw measurements (several per neighbour allowed).
    ``known_R`` is the agent's true rotation, used only by the ``translation`` mode
    (the consensus paper's case 1, rotations known and fixed).
    """

    agent: int
    dimension: int
    neighbours: np.ndarray
    to: np.ndarray
    t: np.ndarray
    R: np.ndarray
    initial_t: np.ndarray
    initial_x: np.ndarray
    known_R: np.ndarray | None
    name: str = ""


def local_problem(scenario: Scenario, agent: int) -> LocalProblem:
    """Extract agent ``agent``'s local problem (one pose per agent: pose id = agent id)."""
    if scenario.owner is not None and not np.array_equal(scenario.owner, np.arange(scenario.n)):
        raise SwarmposeError(
            "this scenario gives agents several poses (owner); the consensus agent needs one pose per agent"
        )
    if not 0 <= agent < scenario.n:
        raise SwarmposeError(f"--id {agent} is not an agent of scenario {scenario.name!r} (ids 0..{scenario.n - 1})")
    g = scenario.measurements
    mine = np.flatnonzero(g.i == agent)
    return LocalProblem(
        agent=agent,
        dimension=scenario.dimension,
        neighbours=np.unique(g.j[mine]),
        to=g.j[mine].copy(),
        t=g.t[mine].copy(),
        R=g.R[mine].copy(),
        initial_t=scenario.initial_t[agent].copy(),
        initial_x=scenario.initial_x[agent].copy(),
        known_R=None if scenario.truth_R is None else scenario.truth_R[agent].copy(),
        name=scenario.name,
    )
