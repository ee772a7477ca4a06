"""``swarmpose bench robust``: GNC-TLS around RS+PS against GTSAM's ``GncLMOptimizer`` and plain RS+PS.

For each g2o file (the shared datasets present and the graphs shipped in ``tests/data``, each name
once) and each outlier fraction: the graph corrupted by :func:`~swarmpose.tools.scenarios.corrupt.corrupt`
(loop closures replaced, seeded), then in this one process

* ``gnc-tls``: :func:`~swarmpose.pgo.robust.solve_robust`, TLS, odometry trusted, default c̄²;
* ``gtsam``: GTSAM's initialisation (``InitializePose3``/``lago``) + ``GncLMOptimizer`` with the TLS
  loss, the odometry factors as known inliers and the inlier threshold c̄² on each factor's error
  (the factors of :func:`~swarmpose.tools.bench.solve.gtsam_problem`, precisions 4κ and 2τ, have
  error ½‖whitened‖² = f's term, so both decide on the same r² ≤ c̄²); rejected: weight < ½; with
  ``--gtsam-timeout S`` in a forked child given S wall seconds (:func:`~swarmpose.tools.bench.deadline.call_within`),
  a late call stopped and its row marked ``finished: false``;
* ``rs+ps``: the plain pipeline, the non-robust row (it rejects nothing);
* ``team-K`` (``--agents K,…``): the distributed GNC-TLS of the gauss-newton block method
  (:mod:`swarmpose.gauss_newton.robust.agent`), odometry trusted, the poses split into K contiguous
  trajectories, run by the simulator's ``gauss-seidel`` schedule — which is what a team of agent
  processes runs, bit for bit (the agent module's "Rounds") — with ``same_as_centralized``: its
  rejected set is ``gnc-tls``'s exactly.  The block method leaves the gauge free, so a team's
  estimate is first moved rigidly to put its pose 0 on the reference's (:func:`in_gauge_of`).

Scored against the side list of true outliers: precision and recall of the rejected set, f on the
true inliers at the estimate against the optimum of the inlier graph (RS+PS on the graph without the
true outliers), the RMS position error to that optimum (same gauge, no alignment; a team's: below)
and wall time.
"""

from __future__ import annotations

import importlib.util
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.gauss_newton.block.agent import SOR_RELAXATION, BlockOptions
from swarmpose.gauss_newton.robust.agent import TeamRobust
from swarmpose.geometry import so2
from swarmpose.pgo.cost import sesync_cost
from swarmpose.pgo.pipeline import solve
from swarmpose.pgo.robust import (
    GNC_TLS,
    REJECT_BELOW,
    RobustOptions,
    default_threshold,
    inlier_graph,
    solve_robust,
    trusted_measurements,
)
from swarmpose.problem.graph import PoseGraph
from swarmpose.runtime.arguments import non_negative_int, positive
from swarmpose.runtime.flags import flag
from swarmpose.tools.bench.deadline import call_within
from swarmpose.tools.bench.measures import DEFAULT_DATASETS_DIR
from swarmpose.tools.bench.solve import gtsam_problem
from swarmpose.tools.formats.g2o import read_g2o
from swarmpose.tools.scenarios.corrupt import corrupt
from swarmpose.tools.simulation.gauss_newton import simulate, team_from_graph
from swarmpose.tools.simulation.robust import team_weights

SHIPPED_DIR = Path(__file__).resolve().parents[2] / "tests" / "data"
FRACTIONS = (0.0, 0.05, 0.1, 0.2)
# Rounds a team may take before its row says it is not done.
TEAM_MAX_ROUNDS = 100_000


def _fractions(text: str) -> tuple[float, ...]:
    """A comma-separated list of fractions in [0, 1]."""
    import argparse

    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected fractions like 0,0.05,0.1, got {text!r}") from None
    if not all(0.0 <= v <= 1.0 for v in values):
        raise argparse.ArgumentTypeError(f"fractions must be in [0, 1], got {text}")
    return values


def _names(text: str) -> tuple[str, ...]:
    return tuple(x for x in text.split(",") if x)


def _team_sizes(text: str) -> tuple[int, ...]:
    """A comma-separated list of team sizes ≥ 2."""
    import argparse

    try:
        values = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected team sizes like 4,8, got {text!r}") from None
    if not all(v >= 2 for v in values):
        raise argparse.ArgumentTypeError(f"team sizes must be ≥ 2, got {text}")
    return values


@dataclass(frozen=True)
class RobustBench:
    """``bench robust``: the folders, the files, the outlier fractions, the seed, GTSAM or not."""

    datasets: str = flag(str(DEFAULT_DATASETS_DIR), "--datasets", "folder of .g2o files (skipped if absent)",
                         metavar="DIR")
    files: tuple[str, ...] = flag((), "--files", "only these file names (comma-separated)", parse=_names,
                                  metavar="A.g2o,B.g2o")
    fractions: tuple[float, ...] = flag(FRACTIONS, "--fractions", "outlier fractions (default 0,0.05,0.1,0.2)",
                                        parse=_fractions, metavar="F,F,…")
    seed: int = flag(1, "--seed", "seed of scenario corrupt", parse=non_negative_int)
    no_gtsam: bool = flag(False, "--no-gtsam", "skip GTSAM even when installed", switch=True)
    gtsam_timeout: float | None = flag(None, "--gtsam-timeout", "stop a GTSAM call after S wall seconds "
                                       "(default: no limit)", parse=positive, metavar="S")
    agents: tuple[int, ...] = flag((), "--agents", "also the distributed GNC-TLS on K-agent splits, each K "
                                   "(comma-separated; default none)", parse=_team_sizes, metavar="K,K,…")


def bench_files(options: RobustBench) -> list[Path]:
    """The g2o files: the shared folder's (when present), then the shipped ones not already there."""
    found: dict[str, Path] = {}
    for folder in (Path(options.datasets), SHIPPED_DIR):
        for path in sorted(folder.glob("*.g2o")) if folder.is_dir() else []:
            found.setdefault(path.name, path)
    return [p for name, p in sorted(found.items()) if not options.files or name in options.files]


def gtsam_gnc(graph: PoseGraph, c2: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """GTSAM initialisation + ``GncLMOptimizer`` (TLS, odometry known inliers, threshold c̄²):
    positions, rotations and the measurements' weights."""
    import gtsam

    G = gtsam_problem(graph)  # the prior on pose 0 is factor m
    init = gtsam.InitializePose3.initialize(G) if graph.dimension == 3 else gtsam.lago.initialize(G)
    params = gtsam.GncLMParams(gtsam.LevenbergMarquardtParams())
    params.setLossType(gtsam.GncLossType.TLS)
    params.setKnownInliers([int(k) for k in np.flatnonzero(trusted_measurements(graph, True))] + [graph.m])
    optimizer = gtsam.GncLMOptimizer(G, init, params)
    optimizer.setInlierCostThresholds(c2)
    values = optimizer.optimize()
    weights = np.asarray(optimizer.getWeights())[: graph.m]
    if graph.dimension == 3:
        poses = gtsam.utilities.extractPose3(values)
        return np.ascontiguousarray(poses[:, 9:]), np.ascontiguousarray(poses[:, :9].reshape(-1, 3, 3)), weights
    poses = gtsam.utilities.extractPose2(values)
    return np.ascontiguousarray(poses[:, :2]), so2.exp(poses[:, 2]), weights


def score(rejected: np.ndarray, truth: np.ndarray, inliers: PoseGraph, optimum: tuple[np.ndarray, float],
          t: np.ndarray, R: np.ndarray, seconds: float) -> dict[str, Any]:
    """Precision/recall of ``rejected`` against ``truth``, f on the true inliers against their optimum
    (``optimum`` = (positions, f)), RMS position error to those positions, time."""
    hits = np.intersect1d(rejected, truth).size
    cost = sesync_cost(inliers, t, R).total
    return {
        "rejected": int(rejected.size), "true_positives": hits,
        "precision": hits / rejected.size if rejected.size else 1.0,
        "recall": hits / truth.size if truth.size else 1.0,
        "inlier_cost": cost, "inlier_cost_excess": cost / optimum[1] - 1.0,
        "rms_m": float(np.sqrt(np.mean(np.sum((t - optimum[0]) ** 2, axis=1)))), "time_s": seconds,
    }


def _timed(fn: Callable[[], Any]) -> tuple[Any, float, float]:
    """``fn()``, its wall seconds and this process's CPU seconds (every thread: GTSAM's and BLAS's too)."""
    start, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - start, time.process_time() - cpu


def gtsam_row(g: PoseGraph, truth: np.ndarray, inliers: PoseGraph, optimum: tuple[np.ndarray, float],
              timeout: float | None) -> dict[str, Any]:
    """The ``gtsam`` row: scored as the others, ``finished: true``; or, stopped after ``timeout`` wall
    seconds, ``{finished: false, timeout_s, time_s, cpu_s}``."""
    c2 = default_threshold(g.dimension)
    if timeout is None:
        (t, R, w), seconds, cpu = _timed(lambda: gtsam_gnc(g, c2))
    else:
        out = call_within(lambda: gtsam_gnc(g, c2), timeout)
        if not out.finished:
            return {"finished": False, "timeout_s": timeout, "time_s": out.seconds, "cpu_s": out.cpu_s}
        (t, R, w), seconds, cpu = out.value, out.seconds, out.cpu_s
    return {**score(np.flatnonzero(w < 0.5), truth, inliers, optimum, t, R, seconds), "cpu_s": cpu, "finished": True}


def in_gauge_of(t: np.ndarray, R: np.ndarray, reference_t: np.ndarray,
                reference_R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Poses ``(t, R)`` moved by the rigid motion that takes pose 0 ``(t[0], R[0])`` onto the reference's."""
    turn = reference_R[0] @ R[0].T
    return (t - t[0]) @ turn.T + reference_t[0], turn @ R


def team_row(g: PoseGraph, agents: int, truth: np.ndarray, inliers: PoseGraph, optimum: tuple[np.ndarray, float],
             optimum_R: np.ndarray, central: np.ndarray) -> dict[str, Any]:
    """The ``team-K`` row (module docstring): scored as the others (in the gauge of the optimum, whose
    rotations are ``optimum_R``), with the rounds, whether the team's GNC is done, and whether it
    rejected the centralized set ``central``."""
    if agents > g.n:
        raise SwarmposeError(f"--agents {agents}: the graph has only {g.n} poses")
    owner = (np.arange(g.n) * agents // g.n).astype(np.int64)
    t0 = g.initial_t if g.initial_t is not None else np.zeros((g.n, g.dimension))
    R0 = g.initial_R if g.initial_R is not None else np.tile(np.eye(g.dimension), (g.n, 1, 1))
    team = team_from_graph(g, owner, t0, R0)
    robust = TeamRobust(RobustOptions(trust_odometry=True), agents)
    run, seconds, cpu = _timed(lambda: simulate(team, options=BlockOptions(relaxation=SOR_RELAXATION),
                                                max_rounds=TEAM_MAX_ROUNDS, robust=robust))
    assert run.robust_agents is not None
    rejected = np.flatnonzero(team_weights(g, run.robust_agents) < REJECT_BELOW[GNC_TLS])
    t, R = in_gauge_of(run.t, run.R, optimum[0], optimum_R)
    return {**score(rejected, truth, inliers, optimum, t, R, seconds), "cpu_s": cpu, "agents": agents,
            "rounds": run.rounds, "done": run.converged, "same_as_centralized": bool(np.array_equal(rejected, central))}


def bench_case(graph: PoseGraph, fraction: float, seed: int, use_gtsam: bool,
               gtsam_timeout: float | None = None, agents: tuple[int, ...] = ()) -> dict[str, Any]:
    """One file at one outlier fraction: the rows of the module docstring."""
    corrupted = corrupt(graph, fraction, seed)
    truth = np.array([o["edge"] for o in corrupted.outliers], dtype=np.int64)
    g = corrupted.graph
    inliers = inlier_graph(g, truth)
    clean = solve(inliers)
    optimum = (clean.t, clean.cost.total)
    row: dict[str, Any] = {"fraction": fraction, "outliers": int(truth.size), "m": g.m,
                           "inlier_optimum": clean.cost.total, "load": os.getloadavg()[0]}
    fit, seconds, cpu = _timed(lambda: solve_robust(g, RobustOptions(trust_odometry=True)))
    row["gnc-tls"] = {**score(fit.rejected, truth, inliers, optimum, fit.solution.t, fit.solution.R, seconds),
                      "cpu_s": cpu, "updates": fit.updates}
    plain, seconds, cpu = _timed(lambda: solve(g))
    row["rs+ps"] = {**score(np.zeros(0, dtype=np.int64), truth, inliers, optimum, plain.t, plain.R, seconds),
                    "cpu_s": cpu}
    if use_gtsam:
        row["gtsam"] = gtsam_row(g, truth, inliers, optimum, gtsam_timeout)
    for k in agents:
        row[f"team-{k}"] = team_row(g, k, truth, inliers, optimum, clean.R, fit.rejected)
    return row


def bench_robust(options: RobustBench, progress: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Every file × fraction (:func:`bench_case`); ``progress(row)`` after each."""
    files = bench_files(options)
    if not files:
        raise SwarmposeError(f"no .g2o files in {options.datasets} or {SHIPPED_DIR}")
    use_gtsam = not options.no_gtsam and importlib.util.find_spec("gtsam") is not None
    rows = []
    for path in files:
        graph = read_g2o(path)
        for fraction in options.fractions:
            row = {"file": path.name, **bench_case(graph, fraction, options.seed, use_gtsam, options.gtsam_timeout,
                                                   options.agents)}
            rows.append(row)
            if progress is not None:
                progress(row)
    return {"seed": options.seed, "gtsam": use_gtsam, "gtsam_timeout_s": options.gtsam_timeout,
            "fractions": list(options.fractions), "agents": list(options.agents), "cases": rows}


def table(rows: list[dict[str, Any]]) -> str:
    """The markdown table of docs/robust.md."""
    columns = ("file", "outliers", "method", "rejected", "precision", "recall", "inlier f excess", "RMS m", "CPU s",
               "wall s", "load")
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        teams = sorted((m for m in r if m.startswith("team-")), key=lambda m: int(m.split("-")[1]))
        for method in ("gnc-tls", "gtsam", "rs+ps", *teams):
            x = r.get(method)
            if x is None:
                continue
            scored = ([str(x["rejected"]), f"{x['precision']:.3f}", f"{x['recall']:.3f}",
                       f"{x['inlier_cost_excess']:.2e}", f"{x['rms_m']:.3g}"] if x.get("finished", True)
                      else [f"did not finish within {x['timeout_s']:g} s", "—", "—", "—", "—"])
            label = method if "rounds" not in x else (
                f"{method} ({x['rounds']} rounds{'' if x['done'] else ', not done'}; "
                f"{'the' if x['same_as_centralized'] else 'not the'} gnc-tls set)")
            cells = [r["file"], f"{r['fraction']:.0%} ({r['outliers']})", label, *scored,
                     f"{x.get('cpu_s', float('nan')):.2f}", f"{x['time_s']:.2f}", f"{r['load']:.1f}"]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
