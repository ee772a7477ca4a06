"""A scenario processed for the consensus law as its agents would, and Theorem 3 as the target.

:func:`build_problem` runs every agent's start-up processing (:func:`~.law.locals_from_graph`,
the pairwise consistency of (19)/(20)) on a whole scenario and factorises the Theorem 3 solver
once; :func:`evaluate` measures a team state's distance to the equilibrium set.  The simulator,
the observer's judgement and the tests all judge against this one definition.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from swarmpose.consensus.equilibrium import Equilibrium, is_minimally_consistent, relative_distance
from swarmpose.consensus.law import (
    LocalMeasurements,
    StackedMeasurements,
    check_choice,
    locals_from_graph,
    stack,
    step_size,
)
from swarmpose.consensus.robust import PairwiseTest
from swarmpose.errors import SwarmposeError
from swarmpose.geometry import rotation
from swarmpose.problem.graph import components
from swarmpose.problem.scenario import Scenario


@dataclass(frozen=True)
class Problem:
    """A scenario prepared for the law: per-agent data, stacked data, Theorem 3 solver, start."""

    mode: str
    law: str
    consistency: str
    locals: list[LocalMeasurements]
    stacked: StackedMeasurements
    equilibrium: Equilibrium
    t0: np.ndarray
    x0: np.ndarray
    truth_t: np.ndarray | None
    truth_R: np.ndarray | None

    @property
    def n(self) -> int:
        return self.stacked.n

    @cached_property
    def rotation_target(self) -> tuple[np.ndarray, np.ndarray]:
        """``δ_x`` (constant) and its zero-mean formation ``−L⁺δ_x``."""
        delta = self.stacked.rotation_offsets()
        return delta, self.equilibrium.formation(delta)

    @property
    def rejected(self) -> list[tuple[int, int]]:
        """The edges the pairwise test dropped (:func:`rejected_edges`)."""
        return rejected_edges(self.locals)

    def default_step_size(self) -> float:
        """:func:`swarmpose.consensus.law.step_size` of the graph's largest degree."""
        return step_size(int(self.stacked.degrees.max()))


def rejected_edges(locals_: list[LocalMeasurements]) -> list[tuple[int, int]]:
    """The dropped edges ``(a, b)``, ``a < b``, sorted; raises unless both agents of each dropped it."""
    said = {(loc.agent, j) for loc in locals_ for j in loc.rejected}
    one_sided = sorted((a, b) for a, b in said if (b, a) not in said)
    if one_sided:
        raise SwarmposeError(f"agents disagree on dropped edges: {one_sided} dropped by one side only")
    return sorted((a, b) for a, b in said if a < b)


def check_kept_graph(n: int, edges: np.ndarray, rejected: list[tuple[int, int]]) -> None:
    """Theorem 3 needs the kept graph connected: a one-line error naming the parts otherwise."""
    parts = components(n, edges[:, 0], edges[:, 1]) if len(edges) else [[v] for v in range(n)]
    if len(parts) > 1:
        shown = "; ".join(str(p) if len(p) <= 8 else f"[{p[0]}, … {len(p)} agents]" for p in parts[:4])
        raise SwarmposeError(f"dropping the wrong edges {rejected} leaves the graph in {len(parts)} parts "
                             f"({shown}): Theorem 3 needs it connected; raise --threshold")


def default_law(consistency: str) -> str:
    """Law (21) unless ``raw``, where (3a) with the raw measurements reproduces Fig. 2's dotted case."""
    return "3a" if consistency == "raw" else "21"


def build_problem(
    scenario: Scenario, mode: str = "pose", consistency: str = "pairwise", law: str | None = None,
    robust: PairwiseTest | None = None,
) -> Problem:
    """Process a scenario's measurements exactly as its agents would (:func:`locals_from_graph`),
    with the pairwise test ``robust`` if given (the kept graph must stay connected)."""
    if scenario.owner is not None and not np.array_equal(scenario.owner, np.arange(scenario.n)):
        raise SwarmposeError("the consensus estimator needs one pose per agent; this scenario has an owner map")
    if scenario.n < 2:
        raise SwarmposeError("the consensus estimator needs at least 2 agents")
    law = default_law(consistency) if law is None else law
    check_choice(mode, law)
    known = None
    x0 = scenario.initial_x.astype(np.float64).copy()
    if mode == "translation":
        if scenario.truth_R is None:
            raise SwarmposeError(
                "translation mode holds the rotations at their true values; this scenario has no truth"
            )
        known = scenario.truth_R
        x0 = rotation.log(scenario.truth_R)
    locals_ = locals_from_graph(scenario.measurements, consistency, known, robust)
    stacked = stack(locals_, scenario.n)
    if robust is not None:
        check_kept_graph(scenario.n, stacked.edges, rejected_edges(locals_))
    return Problem(mode=mode, law=law, consistency=consistency, locals=locals_, stacked=stacked,
                   equilibrium=Equilibrium(scenario.n, stacked.edges), t0=scenario.initial_t.astype(np.float64).copy(),
                   x0=x0, truth_t=scenario.truth_t, truth_R=scenario.truth_R)


@dataclass
class Evaluation:
    """State versus Theorem 3 at one instant."""

    t_eq: np.ndarray
    x_eq: np.ndarray
    distance: float
    distance_t: float | None
    distance_x: float | None
    distance_t_set: float | None
    delta_t: np.ndarray | None
    delta_x: np.ndarray | None
    consistent: bool


def evaluate(problem: Problem, t: np.ndarray, x: np.ndarray, mean_preserving: bool) -> Evaluation:
    """Distances of ``(t, x)`` to the Theorem 3 target.

    Rotations: the nearest point of the set.  Translations: the point with the initial
    mean when ``mean_preserving`` (synchronous schedule; the mean is invariant under
    minimal consistency), else the nearest point of the set; in pose mode the offsets
    ``δ_t`` are evaluated at the rotation target.  ``distance`` is the larger of the two
    relative distances (unit-free); ``distance_t_set`` is always the distance to the set.
    """
    eq, S = problem.equilibrium, problem.stacked
    x_eq, t_eq = x, t
    dist_x = dist_t = dist_t_set = None
    delta_x = delta_t = None
    consistent = True
    if problem.mode != "translation":
        delta_x, shape_x = problem.rotation_target
        x_eq = shape_x + x.mean(axis=0)
        dist_x = relative_distance(x, x_eq)
        consistent &= is_minimally_consistent(delta_x)
    if problem.mode != "rotation":
        delta_t = S.translation_offsets(x_eq, problem.law)
        shape_t = eq.formation(delta_t)
        t_set = shape_t + t.mean(axis=0)
        t_eq = shape_t + problem.t0.mean(axis=0) if mean_preserving else t_set
        dist_t = relative_distance(t, t_eq)
        dist_t_set = relative_distance(t, t_set)
        consistent &= is_minimally_consistent(delta_t)
    distance = max(d for d in (dist_t, dist_x) if d is not None)
    return Evaluation(t_eq, x_eq, distance, dist_t, dist_x, dist_t_set, delta_t, delta_x, consistent)


