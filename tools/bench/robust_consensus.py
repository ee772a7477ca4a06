"""``swarmpose bench robust-consensus``: what wrong edges do to the consensus law, and which statistic finds them.

For each generated scenario (paper ring, random-geometric 3-D and 2-D), each outlier fraction and seed,
the scenario is corrupted by :func:`~swarmpose.tools.scenarios.corrupt.corrupt_scenario` — ``replace``:
one direction of an edge replaced by a random relative pose, the other direction kept; ``add``: a new
edge whose two directions are exact inverses of one random relative pose (a *consistent* wrong pair) —
and then, all in this process:

* **equilibrium displacement**: the Theorem 3 equilibrium of the corrupted measurements against the
  outlier-free one, per agent (translation mode: the closed-form zero-mean formation; pose mode: the
  synchronous run from the same start, translations and rotation vectors with their means removed);
* **per-edge statistics against the noise model**: the pairwise disagreement ``s`` of
  :mod:`swarmpose.consensus.robust` (χ² with d + r degrees of freedom) and the residual of the edge
  at the corrupted equilibrium, ``‖t̂_j − t̂_i − ½(R̂_i t̃_ij − R̂_j t̃_ji)‖²/(σ_t²/2)`` (plus, in pose mode,
  ``‖x̂_j − x̂_i − x̃'_ij‖²/(σ_r²/2)``), each compared with its χ² 0.9999 quantile: the share of outliers
  and of inliers above it;
* **the rule** (``--robust pairwise``) at the default threshold (0.9999 quantile) and at 0.99: precision
  and recall of the dropped edges against the side list of wrong ones, and whether the kept graph
  stayed connected.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from swarmpose.consensus.law import rotate
from swarmpose.consensus.problem import Problem, build_problem
from swarmpose.consensus.robust import CONFIDENCE, PairwiseTest, chi2_quantile, from_noise
from swarmpose.errors import SwarmposeError
from swarmpose.geometry import rotation
from swarmpose.problem.scenario import Scenario
from swarmpose.runtime.arguments import non_negative_int, positive_int
from swarmpose.runtime.flags import flag
from swarmpose.tools.scenarios.corrupt import corrupt_scenario
from swarmpose.tools.scenarios.generators import paper_ring, random_geometric
from swarmpose.tools.simulation.consensus import run_sync

FRACTIONS = (0.01, 0.05, 0.1)
SCENARIOS: dict[str, Callable[[int], Scenario]] = {
    "paper-ring-5": lambda seed: paper_ring(5, seed),
    "random-geometric-100": lambda seed: random_geometric(100, seed),
    "random-geometric-100-2d": lambda seed: random_geometric(100, seed, dimension=2),
}
# The paper ring's only non-odometry edge is (0, 4): its two directions are the candidates, one is replaced.
RING_FRACTION = 0.5
SYNC_STEPS = 20000
MODES = ("translation", "pose")
# The second threshold the rule is scored at: the centralized GNC's quantile (false drops 1e-2 per edge).
LOOSE_CONFIDENCE = 0.99


def _modes(text: str) -> tuple[str, ...]:
    """A comma-separated list of ``translation`` / ``pose``."""
    import argparse

    modes = tuple(m for m in text.split(",") if m)
    if not modes or not set(modes) <= set(MODES):
        raise argparse.ArgumentTypeError(f"expected modes among {','.join(MODES)}, got {text!r}")
    return modes


@dataclass(frozen=True)
class RobustConsensusBench:
    """``bench robust-consensus``: seeds per case."""

    seeds: int = flag(5, "--seeds", "seeds 0..N-1 per scenario and fraction", parse=non_negative_int)
    modes: tuple[str, ...] = flag(MODES, "--modes", "consensus modes (comma-separated: translation,pose)",
                                  parse=_modes, metavar="M,M")
    steps: int = flag(SYNC_STEPS, "--steps", "pose mode: synchronous steps to reach the equilibrium",
                      parse=positive_int)


def _wrong_edges(outliers: list[dict[str, Any]]) -> set[tuple[int, int]]:
    return {(min(o["from"], o["to"]), max(o["from"], o["to"])) for o in outliers}


def _equilibrium(problem: Problem, steps: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The equilibrium the team reaches: closed form in translation mode, a sync run (≤ ``steps``) in pose mode."""
    if problem.mode == "translation":
        delta = problem.stacked.translation_offsets(problem.x0, problem.law)
        return problem.equilibrium.formation(delta), problem.x0
    run = run_sync(problem, steps=steps, tol=1e-9)
    if not run.converged:
        return None
    return run.t - run.t.mean(axis=0), run.x


def _edge_residuals(problem: Problem, t: np.ndarray, x: np.ndarray, test: PairwiseTest) -> dict[tuple[int, int], float]:
    """The residual statistic of every edge at ``(t, x)`` (module docstring), from the lower id's row."""
    S = problem.stacked
    rows = S.agent < S.neighbour
    a, b = S.agent[rows], S.neighbour[rows]
    R = rotation.exp(x)
    offset = 0.5 * (rotate(R[a], S.t_mine[rows]) - rotate(R[b], S.t_theirs[rows]))
    r_t = t[b] - t[a] - offset
    stat = np.sum(r_t**2, axis=1) / (test.sigma_t**2 / 2.0)
    if problem.mode != "translation":
        r_x = x[b] - x[a] - S.x_offset[rows]
        stat = stat + np.sum(r_x**2, axis=1) / (test.sigma_r**2 / 2.0)
    return {(int(i), int(j)): float(v) for i, j, v in zip(a, b, stat, strict=True)}


def _pairwise(scenario: Scenario, test: PairwiseTest) -> dict[tuple[int, int], float]:
    """The pairwise statistic ``s`` of every edge (fused measurements, lower id's first)."""
    g = scenario.measurements
    s: dict[tuple[int, int], float] = {}
    first: dict[tuple[int, int], int] = {}
    for k, (i, j) in enumerate(zip(g.i.tolist(), g.j.tolist(), strict=True)):
        first.setdefault((i, j), k)
    for (i, j), k in first.items():
        if i < j:
            back = first[(j, i)]
            s[(i, j)] = test.statistic(g.t[k], g.R[k], g.t[back], g.R[back])
    return s


def _shares(values: dict[tuple[int, int], float], wrong: set[tuple[int, int]], c2: float) -> dict[str, Any]:
    """Share of outliers / inliers above ``c2``, and medians."""
    out_v = [v for e, v in values.items() if e in wrong]
    in_v = [v for e, v in values.items() if e not in wrong]
    return {"threshold": c2,
            "outliers_above": float(np.mean([v > c2 for v in out_v])) if out_v else None,
            "inliers_above": float(np.mean([v > c2 for v in in_v])) if in_v else None,
            "outlier_median": float(np.median(out_v)) if out_v else None,
            "inlier_median": float(np.median(in_v)) if in_v else None,
            "inlier_max": float(np.max(in_v)) if in_v else None}


def _displacement(clean: tuple[np.ndarray, np.ndarray] | None, dirty: tuple[np.ndarray, np.ndarray] | None,
                  mode: str) -> dict[str, float | None]:
    """Per-agent distance between the two equilibria (means removed): median and max."""
    if clean is None or dirty is None:
        return {"t_median_m": None, "t_max_m": None, "x_median_rad": None, "x_max_rad": None}
    dt = np.linalg.norm(dirty[0] - clean[0], axis=1)
    out: dict[str, float | None] = {"t_median_m": float(np.median(dt)), "t_max_m": float(dt.max())}
    if mode == "translation":
        out.update(x_median_rad=None, x_max_rad=None)
    else:
        dx = np.linalg.norm((dirty[1] - dirty[1].mean(axis=0)) - (clean[1] - clean[1].mean(axis=0)), axis=1)
        out.update(x_median_rad=float(np.median(dx)), x_max_rad=float(dx.max()))
    return out


def _rule(dirty: Scenario, mode: str, test: PairwiseTest, wrong: set[tuple[int, int]]) -> dict[str, Any]:
    """Precision/recall of the edges ``--robust pairwise`` drops; ``connected`` false if the kept graph split."""
    try:
        dropped = set(build_problem(dirty, mode, robust=test).rejected)
        connected = True
    except SwarmposeError:
        dropped = {e for e, s in _pairwise(dirty, test).items() if not s <= test.threshold}
        connected = False
    hit = len(dropped & wrong)
    return {"dropped": len(dropped), "wrong": len(wrong), "true_positives": hit,
            "precision": hit / len(dropped) if dropped else None, "recall": hit / len(wrong) if wrong else None,
            "connected": connected}


def case(name: str, seed: int, fraction: float, add: bool, mode: str, steps: int = SYNC_STEPS) -> dict[str, Any]:
    """One row: scenario ``name`` with seed, corruption, mode (module docstring)."""
    clean = SCENARIOS[name](seed)
    dirty, outliers = corrupt_scenario(clean, fraction, seed, add)
    test = from_noise(clean.noise, clean.dimension)
    wrong = _wrong_edges(outliers)
    clean_eq = _equilibrium(build_problem(clean, mode), steps)
    dirty_problem = build_problem(dirty, mode)
    dirty_eq = _equilibrium(dirty_problem, steps)
    dof_res = clean.dimension + (0 if mode == "translation" else rotation.rotation_dim(clean.dimension))
    row: dict[str, Any] = {"scenario": name, "seed": seed, "fraction": fraction,
                           "corruption": "add" if add else "replace", "mode": mode,
                           "edges": len(dirty.edges), "wrong_edges": len(wrong),
                           "displacement": _displacement(clean_eq, dirty_eq, mode),
                           "pairwise": _shares(_pairwise(dirty, test), wrong, test.threshold)}
    if dirty_eq is not None:
        res = _edge_residuals(dirty_problem, dirty_eq[0], dirty_eq[1], test)
        row["residual"] = _shares(res, wrong, chi2_quantile(CONFIDENCE, dof_res))
    else:
        row["residual"] = None
    row["rule"] = _rule(dirty, mode, test, wrong)
    loose = replace(test, threshold=chi2_quantile(LOOSE_CONFIDENCE, test_dof(clean.dimension)))
    row["rule_loose"] = _rule(dirty, mode, loose, wrong)
    return row


def bench_robust_consensus(options: RobustConsensusBench,
                           progress: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Every case of the module docstring; ``rows`` in order, ``summary`` pooled over seeds."""
    rows = []
    for name in SCENARIOS:
        fractions = (RING_FRACTION,) if name.startswith("paper-ring") else FRACTIONS
        for fraction in fractions:
            for add in (False, True):
                for mode in options.modes:
                    for seed in range(options.seeds):
                        row = case(name, seed, fraction, add, mode, options.steps)
                        rows.append(row)
                        if progress is not None:
                            progress(row)
    return {"rows": rows, "summary": summary(rows)}


def test_dof(dimension: int) -> int:
    """Degrees of freedom of the pairwise statistic: d + r."""
    return dimension + rotation.rotation_dim(dimension)


def _scores(rows: list[dict[str, Any]], key: str) -> dict[str, Any]:
    """Pooled precision / recall of one threshold's rule."""
    tp = sum(r[key]["true_positives"] for r in rows)
    dropped = sum(r[key]["dropped"] for r in rows)
    wrong = sum(r[key]["wrong"] for r in rows)
    return {"precision": tp / dropped if dropped else None, "recall": tp / wrong if wrong else None,
            "disconnected_runs": sum(not r[key]["connected"] for r in rows)}


def _pool(rows: list[dict[str, Any]]) -> dict[str, Any]:

    def mean(key: str, sub: str) -> float | None:
        vals = [r[key][sub] for r in rows if r[key] is not None and r[key][sub] is not None]
        return float(np.mean(vals)) if vals else None

    disp = [r["displacement"]["t_max_m"] for r in rows if r["displacement"]["t_max_m"] is not None]
    loose = _scores(rows, "rule_loose")
    return {"runs": len(rows), **_scores(rows, "rule"), "loose_precision": loose["precision"],
            "loose_recall": loose["recall"], "loose_disconnected_runs": loose["disconnected_runs"],
            "pairwise_outliers_above": mean("pairwise", "outliers_above"),
            "pairwise_inliers_above": mean("pairwise", "inliers_above"),
            "residual_outliers_above": mean("residual", "outliers_above"),
            "residual_inliers_above": mean("residual", "inliers_above"),
            "displacement_t_max_m_median": float(np.median(disp)) if disp else None,
            "equilibrium_not_reached": sum(r["residual"] is None for r in rows)}


def summary(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows pooled over seeds: one entry per (scenario, fraction, corruption, mode)."""
    keys = sorted({(r["scenario"], r["fraction"], r["corruption"], r["mode"]) for r in rows})
    out = []
    for key in keys:
        group = [r for r in rows if (r["scenario"], r["fraction"], r["corruption"], r["mode"]) == key]
        out.append({"scenario": key[0], "fraction": key[1], "corruption": key[2], "mode": key[3],
                    **_pool(group)})
    return out


def table(doc: dict[str, Any]) -> str:
    """The summary as a markdown table (docs/robust-consensus.md)."""
    def f(v: Any, fmt: str = ".2f") -> str:
        return "–" if v is None else format(v, fmt)

    lines = ["| scenario | wrong | corruption | mode | runs | precision / recall (0.9999, default) | "
             "precision / recall (0.99) | split | outliers / inliers above (pairwise, 0.9999) | "
             "outliers / inliers above (residual, 0.9999) | "
             "max displacement m (median) | not converged |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in doc["summary"]:
        lines.append(f"| {s['scenario']} | {s['fraction']:g} | {s['corruption']} | {s['mode']} | {s['runs']} | "
                     f"{f(s['precision'])} / {f(s['recall'])} | {f(s['loose_precision'])} / "
                     f"{f(s['loose_recall'])} | {s['disconnected_runs']}, {s['loose_disconnected_runs']} | "
                     f"{f(s['pairwise_outliers_above'])} / "
                     f"{f(s['pairwise_inliers_above'], '.3f')} | {f(s['residual_outliers_above'])} / "
                     f"{f(s['residual_inliers_above'], '.3f')} | {f(s['displacement_t_max_m_median'], '.3g')} | "
                     f"{s['equilibrium_not_reached']} |")
    return "\n".join(lines)
