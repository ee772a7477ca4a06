"""The observer's judgement of a consensus team: the Theorem 3 equilibrium set of the very offsets
the agents use.

The observer processes the gathered raw measurements exactly as the agents do
(:func:`~.law.locals_from_graph` with the agents' announced consistency option and pairwise test,
whose dropped edges it reports under ``rejected``), then measures the team's distance to the set
(:func:`~.problem.evaluate`) and diagnoses minimal consistency.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from swarmpose.consensus.equilibrium import Equilibrium, drift, is_minimally_consistent, minimal_violation
from swarmpose.consensus.law import locals_from_graph, stack
from swarmpose.consensus.messages import MeasurementSet, State, decode_state
from swarmpose.consensus.problem import Evaluation, Problem, check_kept_graph, evaluate, rejected_edges
from swarmpose.errors import SwarmposeError
from swarmpose.geometry import rotation
from swarmpose.problem.graph import PoseGraph
from swarmpose.problem.scenario import Scenario
from swarmpose.runtime.wire import Rejected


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


class ConsensusJudge:
    """Theorem 3 reference of a consensus team, from its gathered measurements."""

    kind = "consensus"
    estimate_key = "state"

    def __init__(self, meas: Mapping[int, MeasurementSet], scenario: Scenario | None = None) -> None:
        self.agents, self.graph = graph_from_measurements(meas)
        self.pose_ids = self.owner = np.array(self.agents, dtype=np.int64)  # one pose per agent
        settings = {(m.estimator, m.mode, m.law, m.consistency, m.robust) for m in meas.values()}
        if len(settings) != 1:
            raise SwarmposeError("agents disagree on estimator/mode/law/consistency/robust: "
                                 f"{sorted(map(str, settings))}")
        _, self.mode, self.law, self.consistency, robust = settings.pop()
        known = None
        if self.mode == "translation":
            known = np.stack([_known_rotation(meas[a]) for a in self.agents])
        locals_ = locals_from_graph(self.graph, self.consistency, known, robust)
        stacked = stack(locals_, self.graph.n)
        self.robust = robust
        self.rejected = [(self.agents[a], self.agents[b]) for a, b in rejected_edges(locals_)]
        if robust is not None:
            check_kept_graph(self.graph.n, stacked.edges, self.rejected)
        n, d = self.graph.n, self.graph.dimension
        truth_t = truth_R = None
        if scenario is not None and scenario.truth_t is not None and scenario.n == n:
            truth_t, truth_R = scenario.truth_t, scenario.truth_R
        self.problem = Problem(mode=self.mode, law=self.law, consistency=self.consistency, locals=locals_,
                               stacked=stacked, equilibrium=Equilibrium(n, stacked.edges), t0=np.zeros((n, d)),
                               x0=np.zeros((n, rotation.rotation_dim(d))), truth_t=truth_t, truth_R=truth_R)
        self.eps = self.problem.default_step_size()
        self._offsets: dict[str, np.ndarray] = {}
        if self.mode != "translation":
            self._offsets["x"] = stacked.rotation_offsets()
        self.consistent = all(is_minimally_consistent(v) for v in self._offsets.values())

    def decode_estimate(self, payload: bytes, agent: int) -> State | Rejected:
        return decode_state(payload, agent, self.graph.dimension)

    def _stack(self, estimates: Mapping[int, State]) -> tuple[np.ndarray, np.ndarray]:
        return np.stack([estimates[a].t for a in self.agents]), np.stack([estimates[a].x for a in self.agents])

    def evaluate(self, estimates: Mapping[int, State]) -> tuple[float, dict[int, float], float]:
        """(relative distance to the set, per-agent shares, residual) of the team's latest states."""
        t, x = self._stack(estimates)
        distance, per_agent = self.distance(t, x)
        return distance, per_agent, self.residual(t, x)

    def poses(self, estimates: Mapping[int, State]) -> tuple[np.ndarray, np.ndarray]:
        t, x = self._stack(estimates)
        return t, rotation.exp(x)

    def truth(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        p = self.problem
        if p.truth_t is None or p.truth_R is None:
            return None
        return p.truth_t, p.truth_R, p.stacked.edges

    def norms(self, estimate: State) -> tuple[float, float | None]:
        return float(np.linalg.norm(estimate.t)), float(np.linalg.norm(estimate.x))

    def mean_translation(self, estimates: Mapping[int, State]) -> np.ndarray:
        return self._stack(estimates)[0].mean(axis=0)

    def estimates_report(self, estimates: Mapping[int, State]) -> list[dict[str, Any]]:
        return [{"id": a, "t": estimates[a].t.tolist(), "x": estimates[a].x.tolist()} for a in self.agents
                if a in estimates]

    def reference_report(self, estimates: Mapping[int, State]) -> list[dict[str, Any]]:
        """The nearest point of the equilibrium set, per agent."""
        eq_t, eq_x = self.nearest(*self._stack(estimates))
        return [{"id": a, "t": eq_t[k].tolist(), "x": eq_x[k].tolist()} for k, a in enumerate(self.agents)]

    def extra_report(self, estimates: Mapping[int, State]) -> dict[str, Any]:
        """``rejected``: the edges the agents' pairwise test dropped (only when they run one)."""
        if self.robust is None:
            return {}
        return {"rejected": [{"from": a, "to": b, "rule": "pairwise"} for a, b in self.rejected]}

    def diagnosis(self, tol: float) -> str:
        if not self.consistent:
            v = self.violation
            return (f"inconsistent measurements (minimal consistency violated: ‖Σδx‖ = "
                    f"{v['minimal_violation_x']:.3g}, ‖Σδt‖ = {v['minimal_violation_t']:.3g}): "
                    "no equilibrium, the mean drifts")
        return f"measurements minimally consistent; Theorem 3 equilibrium known; tol {tol:g}"

    def _evaluate(self, t: np.ndarray, x: np.ndarray) -> Evaluation:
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


def _known_rotation(meas: MeasurementSet) -> np.ndarray:
    """The true rotation a ``translation``-mode agent announces with its measurements."""
    if meas.known_R is None:
        raise SwarmposeError(f"agent {meas.id} runs translation mode but announces no known rotation")
    return meas.known_R
