"""The observer's judgement of a gauss-newton team: the centralized maximum-likelihood optimum.

From the gathered measurements (each agent serves those whose first pose it owns, so each
counts once) the observer rebuilds the pose graph and solves it with RS+PS; the team is judged
by the relative gap ``(f(team) − f*)/f*`` of the SE-Sync cost.  Both methods serve every own
pose on the ``estimate`` queryable, which is where the observer reads them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.gauss_newton.messages import PoseMeasurementSet, PoseState, decode_pose_state
from swarmpose.geometry.rotation import project
from swarmpose.pgo.cost import sesync_cost
from swarmpose.pgo.pipeline import solve
from swarmpose.problem.graph import PoseGraph
from swarmpose.problem.scenario import Scenario
from swarmpose.runtime.wire import Rejected


class GaussNewtonJudge:
    """The centralized RS+PS optimum of a gauss-newton team, from its gathered measurements."""

    kind = "gauss-newton"
    estimate_key = "estimate"
    consistent = True
    violation = None
    drift = None

    def __init__(self, meas: Mapping[int, PoseMeasurementSet], scenario: Scenario | None = None) -> None:
        self.agents = sorted(meas)
        owned = np.concatenate([meas[a].owned for a in self.agents])
        n = int(owned.max()) + 1
        if len(owned) != n or len(np.unique(owned)) != n:
            raise SwarmposeError(f"the agents' poses are not exactly 0..{n - 1}: the team is incomplete")

        def joined(name: str) -> np.ndarray:
            return np.concatenate([getattr(meas[a], name) for a in self.agents])

        self.pose_ids = np.arange(n)
        self.owner = np.zeros(n, dtype=np.int64)
        for a in self.agents:
            self.owner[meas[a].owned] = a
        d = meas[self.agents[0]].dimension
        self.graph = PoseGraph(dimension=d, n=n, i=joined("i"), j=joined("j"), t=joined("t"), R=joined("R"),
                               kappa=joined("kappa"), tau=joined("tau"))
        self.optimum = solve(self.graph, method="rs+ps")
        self.f_star = float(self.optimum.cost.total)
        self.scenario = scenario
        self.cost: float | None = None

    def decode_estimate(self, payload: bytes, agent: int) -> PoseState | Rejected:
        return decode_pose_state(payload, agent, self.graph.dimension)

    def _poses(self, estimates: Mapping[int, PoseState]) -> tuple[np.ndarray, np.ndarray]:
        d = self.graph.dimension
        t, R = np.zeros((self.graph.n, d)), np.zeros((self.graph.n, d, d))
        for a in self.agents:
            t[estimates[a].ids], R[estimates[a].ids] = estimates[a].t, estimates[a].R
        return t, R

    def poses(self, estimates: Mapping[int, PoseState]) -> tuple[np.ndarray, np.ndarray]:
        t, R = self._poses(estimates)
        return t, project(R)

    def evaluate(self, estimates: Mapping[int, PoseState]) -> tuple[float, dict[int, float], float]:
        """(relative cost gap to the centralized optimum, {}, team cost)."""
        t, R = self.poses(estimates)
        self.cost = float(sesync_cost(self.graph, t, R).total)
        return (self.cost - self.f_star) / max(self.f_star, 1e-300), {}, self.cost

    def truth(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The scenario's truth, for one-pose-per-agent teams (the scenario's edges are then the team's)."""
        sc = self.scenario
        if sc is None or sc.truth_t is None or sc.truth_R is None or sc.n != self.graph.n:
            return None
        return sc.truth_t, sc.truth_R, np.asarray(sc.edges)

    def norms(self, estimate: PoseState) -> tuple[float, float | None]:
        return float(np.linalg.norm(estimate.t)), None

    def mean_translation(self, estimates: Mapping[int, PoseState]) -> np.ndarray:
        return self._poses(estimates)[0].mean(axis=0)

    def estimates_report(self, estimates: Mapping[int, PoseState]) -> list[dict[str, Any]]:
        return [{"id": a, "poses": estimates[a].ids.tolist(), "t": estimates[a].t.tolist(),
                 "R": estimates[a].R.tolist()} for a in self.agents if a in estimates]

    def reference_report(self, estimates: Mapping[int, PoseState]) -> None:
        return None

    def diagnosis(self, tol: float) -> str:
        return f"centralized optimum f* = {self.f_star:.10g} (RS+PS); judged by the relative cost gap; tol {tol:g}"

    def extra_report(self, estimates: Mapping[int, PoseState]) -> dict[str, Any]:
        return {"cost": self.cost, "cost_centralized": self.f_star,
                "relative_gap": None if self.cost is None else (self.cost - self.f_star) / self.f_star}
