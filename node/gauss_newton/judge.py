"""The observer's judgement of a gauss-newton team: the centralized maximum-likelihood optimum.

From the gathered measurements (each agent serves those whose first pose it owns, so each
counts once) the observer rebuilds the pose graph and solves it with RS+PS; the team is judged
by the relative gap ``(f(team) − f*)/f*`` of the SE-Sync cost.  Both methods serve every own
pose on the ``estimate`` queryable, which is where the observer reads them.

A robust team (``--robust``, :mod:`swarmpose.gauss_newton.robust.agent`) adds to each estimate the
weights of the measurements its agent decides.  Until every agent says its GNC is done the gap is
infinite; then f* is the RS+PS optimum of the team's own weighted graph (its rejected measurements
at weight ≈ 0), the team is judged by its weighted cost against it, and the report lists the
rejected measurements.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.gauss_newton.messages import PoseMeasurementSet, PoseState, decode_pose_state
from swarmpose.gauss_newton.robust.ledger import ranks
from swarmpose.geometry.rotation import project
from swarmpose.pgo.cost import sesync_cost
from swarmpose.pgo.pipeline import solve
from swarmpose.pgo.robust import GNC_TLS, REJECT_BELOW, weighted_graph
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
        self.weights: np.ndarray | None = None
        self._rows = {key: k for k, key in enumerate(ranks(self.graph.i, self.graph.j))}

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

    def team_weights(self, estimates: Mapping[int, PoseState]) -> np.ndarray | None:
        """Every measurement's weight from the robust fields of the agents' estimates (the decider's),
        or None when some estimate has none."""
        w = np.full(self.graph.m, np.nan)
        for a in self.agents:
            fields = estimates[a].robust
            if fields is None:
                return None
            rows = [self._rows.get(key, -1) for key in ranks(fields.wi, fields.wj)]
            keep = np.array(rows, dtype=np.int64) >= 0
            w[np.array(rows, dtype=np.int64)[keep]] = fields.w[keep]
        return w

    def evaluate(self, estimates: Mapping[int, PoseState]) -> tuple[float, dict[int, float], float]:
        """(relative cost gap to the centralized optimum, {}, team cost); a robust team: infinite
        until every agent is done, then of the weighted cost (module docstring)."""
        t, R = self.poses(estimates)
        w = self.team_weights(estimates)
        if w is None:
            self.cost = float(sesync_cost(self.graph, t, R).total)
            return (self.cost - self.f_star) / max(self.f_star, 1e-300), {}, self.cost
        done = all(estimates[a].robust.done for a in self.agents)  # type: ignore[union-attr]
        if not done or np.isnan(w).any():
            self.cost = None
            return math.inf, {}, math.nan
        if self.weights is None or not np.array_equal(w, self.weights):
            self.weights = w
            self.optimum = solve(weighted_graph(self.graph, w), method="rs+ps")
            self.f_star = float(self.optimum.sesync.total)
        self.cost = float(sesync_cost(weighted_graph(self.graph, w), t, R).total)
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
        out: dict[str, Any] = {"cost": self.cost, "cost_centralized": self.f_star,
                               "relative_gap": None if self.cost is None else (self.cost - self.f_star) / self.f_star}
        w = self.team_weights(estimates)
        if w is not None:
            rejected = np.flatnonzero(w < REJECT_BELOW[GNC_TLS])
            out["rejected"] = [{"from": int(self.graph.i[k]), "to": int(self.graph.j[k]), "weight": float(w[k])}
                               for k in rejected]
            out["weights"] = [None if np.isnan(v) else float(v) for v in w]
            out["robust"] = {"done": all(estimates[a].robust.done for a in self.agents),  # type: ignore[union-attr]
                             "stage": min(estimates[a].robust.stage for a in self.agents)}  # type: ignore[union-attr]
        return out
