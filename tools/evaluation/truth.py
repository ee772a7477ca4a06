"""What the observer judges a team against, built from the measurements it gathered.

For the consensus estimator this is the Theorem 3 equilibrium set of the very offsets the
agents use: the observer processes the gathered raw measurements exactly as the agents do
(:func:`swarmpose.consensus.law.locals_from_graph` with the agents' announced consistency option),
then measures the team's distance to the set (:func:`swarmpose.tools.simulation.consensus.evaluate`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from swarmpose.consensus.law import locals_from_graph, stack
from swarmpose.consensus.equilibrium import Equilibrium, drift, is_minimally_consistent, minimal_violation
from swarmpose.errors import SwarmposeError
from swarmpose.problem.graph import PoseGraph
from swarmpose.problem.scenario import Scenario
from swarmpose.pgo.cost import sesync_cost
from swarmpose.geometry.rotation import project
from swarmpose.pgo.pipeline import solve
from swarmpose.runtime.wire import MeasurementSet, PoseMeasurementSet, PoseState, State
from swarmpose.tools.simulation.consensus import Problem, error_to_truth, evaluate, pose_error_to_truth


def graph_from_measurements(meas: Mapping[int, MeasurementSet]) -> tuple[list[int], PoseGraph]:
    """The directed measurement graph of the gathered ``meas`` (agent ids → indices 0..n-1)."""
    ids = sorted(meas)
    index = {a: k for k, a in enumerate(ids)}
    unknown = sorted({int(j) for m in meas.values() for j in m.to} - set(ids))
    if unknown:
        raise SwarmposeError(f"agents {unknown} are measured but did not answer")
    i = np.concatenate([np.full(len(meas[a].to), index[a]) for a in ids]).astype(np.int64)
    j = np.concatenate([[index[int(b)] for b in meas[a].to] for a in ids]).astype(np.int64)
    t = np.concatenate([meas[a].t for a in ids])
    R = np.concatenate([meas[a].R for a in ids])
    d = meas[ids[0]].dimension
    return ids, PoseGraph(dimension=d, n=len(ids), i=i, j=j, t=t, R=R, kappa=np.ones(len(i)), tau=np.ones(len(i)))


class ConsensusReference:
    """Theorem 3 reference of a consensus team, from its gathered measurements."""

    kind = "consensus"

    def __init__(self, meas: Mapping[int, MeasurementSet], scenario: Scenario | None = None) -> None:
        self.agents, self.graph = graph_from_measurements(meas)
        settings = {(m.estimator, m.mode, m.law, m.consistency) for m in meas.values()}
        if len(settings) != 1:
            raise SwarmposeError(f"agents disagree on estimator/mode/law/consistency: {sorted(settings)}")
        _, self.mode, self.law, self.consistency = settings.pop()
        known = None
        if self.mode == "translation":
            known = np.stack([meas[a].known_R for a in self.agents])
        locals_ = locals_from_graph(self.graph, self.consistency, known)
        stacked = stack(locals_, self.graph.n)
        n, d = self.graph.n, self.graph.dimension
        truth_t = truth_R = None
        if scenario is not None and scenario.truth_t is not None and scenario.n == n:
            truth_t, truth_R = scenario.truth_t, scenario.truth_R
        x0 = np.zeros((n, 3 if d == 3 else 1))
        self.problem = Problem(mode=self.mode, law=self.law, consistency=self.consistency, locals=locals_,
                               stacked=stacked, equilibrium=Equilibrium(n, stacked.edges), t0=np.zeros((n, d)),
                               x0=x0, truth_t=truth_t, truth_R=truth_R)
        self.eps = self.problem.default_step_size()
        self._offsets: dict[str, np.ndarray] = {}
        if self.mode != "translation":
            self._offsets["x"] = stacked.rotation_offsets()
        self.consistent = all(is_minimally_consistent(v) for v in self._offsets.values())

    def _stack(self, estimates: Mapping[int, State]) -> tuple[np.ndarray, np.ndarray]:
        return (np.stack([estimates[a].t for a in self.agents]), np.stack([estimates[a].x for a in self.agents]))

    def evaluate(self, estimates: Mapping[int, State]) -> tuple[float, dict[int, float], float]:
        """(relative distance to the set, per-agent shares, residual) of the team's latest states."""
        t, x = self._stack(estimates)
        distance, per_agent = self.distance(t, x)
        return distance, per_agent, self.residual(t, x)

    def mean_translation(self, estimates: Mapping[int, State]) -> np.ndarray:
        return self._stack(estimates)[0].mean(axis=0)

    def estimates_report(self, estimates: Mapping[int, State]) -> list[dict]:
        return [{"id": a, "t": estimates[a].t.tolist(), "x": estimates[a].x.tolist()} for a in self.agents
                if a in estimates]

    def reference_report(self, estimates: Mapping[int, State]) -> list[dict]:
        """The nearest point of the equilibrium set, per agent."""
        eq_t, eq_x = self.nearest(*self._stack(estimates))
        return [{"id": a, "t": eq_t[k].tolist(), "x": eq_x[k].tolist()} for k, a in enumerate(self.agents)]

    def extra_report(self, estimates: Mapping[int, State]) -> dict:
        return {}

    def _evaluate(self, t: np.ndarray, x: np.ndarray):
        ev = evaluate(self.problem, t, x, mean_preserving=False)
        if ev.delta_t is not None:
            self._offsets["t"] = ev.delta_t
        return ev

    def distance(self, t: np.ndarray, x: np.ndarray) -> tuple[float, dict[int, float]]:
        """Relative distance of the team to the equilibrium set, and each agent's share of it."""
        ev = self._evaluate(t, x)
        scale = max(float(np.linalg.norm(ev.t_eq)) + float(np.linalg.norm(ev.x_eq)), 1e-300)
        per = np.sqrt(np.sum((t - ev.t_eq) ** 2, axis=1) + np.sum((x - ev.x_eq) ** 2, axis=1)) / scale
        if self.mode != "rotation" and ev.delta_t is not None and not is_minimally_consistent(ev.delta_t):
            self.consistent = False
        return ev.distance, {a: float(per[k]) for k, a in enumerate(self.agents)}

    def nearest(self, t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The nearest point of the equilibrium set."""
        ev = self._evaluate(t, x)
        return ev.t_eq, ev.x_eq

    def residual(self, t: np.ndarray, x: np.ndarray) -> float:
        """‖(ṫ, ẋ)‖ of the synchronous law at the team's state (zero at an equilibrium)."""
        t_dot, x_dot = self.problem.stacked.velocities(t, x, self.mode, self.law)
        return float(np.sqrt(np.sum(t_dot**2) + np.sum(x_dot**2)))

    @property
    def violation(self) -> dict[str, float]:
        """Definition 2 on the offsets in use (translation offsets at the last evaluated state)."""
        return {"minimal_violation_t": minimal_violation(self._offsets["t"]) if "t" in self._offsets else 0.0,
                "minimal_violation_x": minimal_violation(self._offsets["x"]) if "x" in self._offsets else 0.0}

    @property
    def drift(self) -> dict[str, Any] | None:
        """Predicted displacement of the mean per synchronous step at the default ε (None if consistent)."""
        if self.consistent:
            return None
        out: dict[str, Any] = {"eps": self.eps}
        for key, delta in self._offsets.items():
            out[key] = None if is_minimally_consistent(delta) else drift(delta, self.eps).tolist()
        return out

    def error_to_truth(self, estimates: Mapping[int, State]) -> dict[str, object] | None:
        """Frame-free error to the scenario's ground truth (None without one)."""
        return _unless_diverged(lambda: error_to_truth(self.problem, *self._stack(estimates), self.graph))


class GaussNewtonReference:
    """The centralized maximum-likelihood reference of a gauss-newton team.

    From the gathered measurements (each agent serves those whose first pose it owns, so
    each counts once) the observer rebuilds the pose graph and solves it with RS+PS; the
    team is judged by the relative gap ``(f(team) − f*)/f*`` of the SE-Sync cost.
    """

    kind = "gauss-newton"
    consistent = True
    violation = None
    drift = None

    def __init__(self, meas: Mapping[int, PoseMeasurementSet], scenario: Scenario | None = None) -> None:
        self.agents = sorted(meas)
        owned = np.concatenate([meas[a].owned for a in self.agents])
        n = int(owned.max()) + 1
        if len(owned) != n or len(np.unique(owned)) != n:
            raise SwarmposeError(f"the agents' poses are not exactly 0..{n - 1}: the team is incomplete")
        cat = lambda name: np.concatenate([getattr(meas[a], name) for a in self.agents])  # noqa: E731
        d = meas[self.agents[0]].dimension
        self.graph = PoseGraph(dimension=d, n=n, i=cat("i"), j=cat("j"), t=cat("t"), R=cat("R"), kappa=cat("kappa"),
                               tau=cat("tau"))
        self.optimum = solve(self.graph, method="rs+ps")
        self.f_star = float(self.optimum.cost.total)
        self.scenario = scenario
        self.cost: float | None = None

    def _poses(self, estimates: Mapping[int, PoseState]) -> tuple[np.ndarray, np.ndarray]:
        d = self.graph.dimension
        t, R = np.zeros((self.graph.n, d)), np.zeros((self.graph.n, d, d))
        for a in self.agents:
            t[estimates[a].ids], R[estimates[a].ids] = estimates[a].t, estimates[a].R
        return t, R

    def evaluate(self, estimates: Mapping[int, PoseState]) -> tuple[float, dict[int, float], float]:
        """(relative cost gap to the centralized optimum, {}, team cost)."""
        t, R = self._poses(estimates)
        self.cost = float(sesync_cost(self.graph, t, project(R)).total)
        return (self.cost - self.f_star) / max(self.f_star, 1e-300), {}, self.cost

    def mean_translation(self, estimates: Mapping[int, PoseState]) -> np.ndarray:
        return self._poses(estimates)[0].mean(axis=0)

    def estimates_report(self, estimates: Mapping[int, PoseState]) -> list[dict]:
        return [{"id": a, "poses": estimates[a].ids.tolist(), "t": estimates[a].t.tolist(),
                 "R": estimates[a].R.tolist()} for a in self.agents if a in estimates]

    def reference_report(self, estimates: Mapping[int, PoseState]) -> None:
        return None

    def extra_report(self, estimates: Mapping[int, PoseState]) -> dict:
        return {"cost": self.cost, "cost_centralized": self.f_star,
                "relative_gap": None if self.cost is None else (self.cost - self.f_star) / self.f_star}

    def error_to_truth(self, estimates: Mapping[int, PoseState]) -> dict[str, object] | None:
        """Frame-free error to the scenario's truth, for one-pose-per-agent teams with truth."""
        sc = self.scenario
        if sc is None or sc.truth_t is None or sc.n != self.graph.n:
            return None
        t, R = self._poses(estimates)
        return _unless_diverged(
            lambda: pose_error_to_truth(sc.truth_t, sc.truth_R, t, project(R), np.asarray(sc.edges), self.graph))


def _unless_diverged(errors: Callable[[], dict[str, object] | None]) -> dict[str, object] | None:
    """``errors()``, or None when a diverged team's estimates — finite, so the wire admitted them,
    but up to ~1e308 — overflow the alignment (its SVD does not converge on infinities): the
    observer must still write its report."""
    with np.errstate(all="ignore"):
        try:
            return errors()
        except np.linalg.LinAlgError:
            return None


def make_reference(meas: Mapping[int, Any], scenario: Scenario | None = None):
    """The reference for the estimator the agents announce in their ``meas`` replies."""
    kinds = {type(m) for m in meas.values()}
    if kinds == {PoseMeasurementSet}:
        return GaussNewtonReference(meas, scenario)
    if kinds == {MeasurementSet}:
        return ConsensusReference(meas, scenario)
    raise SwarmposeError("agents of different estimators answer in the same namespace")
