"""``swarmpose bench solve``: the centralized solvers against GTSAM on the shared datasets.

For each g2o file, in this one process: wall time (median of ``--repeats`` runs, the methods
taking turns so that a change of machine load affects them alike) and cost f of the
chordal initialisation, chordal + RS, and chordal + RS + PS (read excluded, everything else
included), the iteration counts next to the paper's Table II (also with the linearisation (52)
as printed, once), and — when gtsam is installed — GTSAM's initialisation
(``InitializePose3.initialize`` in 3-D, ``lago.initialize`` in 2-D) + Levenberg–Marquardt with
default parameters, each edge an isotropic noise model of precision 4κ on the rotation and 2τ on
the translation (GTSAM then minimises approximately f; its result is evaluated in f).  Also the
peak resident memory of each run and the time of ā (47), on every file and on a 100×100 grid
(n = 10⁴).  The same figures on generated lattice graphs of ``--lattices`` poses, 2-D and 3-D
(:mod:`swarmpose.tools.scenarios.lattice`), timed ``--lattice-repeats`` times since they take
milliseconds.  Every row also has the median CPU seconds of each method (``cpu_s``: the process's
CPU time, which the other jobs of a shared machine disturb less than the wall time) and the
machine's load average when it started (``load_average``: 1, 5, 15 min).  Writes JSON with
``--json`` and prints a table.
"""

from __future__ import annotations

import argparse
import functools
import importlib.util
import os
import resource
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.geometry import so2
from swarmpose.pgo.cost import sesync_cost
from swarmpose.pgo.linearise import LEVER_MEASUREMENT
from swarmpose.pgo.pipeline import solve
from swarmpose.pgo.structure import structural_parameter
from swarmpose.problem.graph import PoseGraph
from swarmpose.runtime.arguments import positive_int
from swarmpose.runtime.flags import flag
from swarmpose.tools.bench.measures import DEFAULT_DATASETS_DIR
from swarmpose.tools.formats.g2o import read_g2o
from swarmpose.tools.scenarios.lattice import NOISE_R_DEG, NOISE_T, lattice, lattice_shape

if TYPE_CHECKING:
    import gtsam  # optional: imported where used, when installed

# "best f measured" of ../shared/datasets/README.md (GTSAM LM from chordal, in f).
README_BEST = {
    "parking-garage.g2o": 1.262524,
    "sphere_bignoise_vertex3.g2o": 2.96176e6,
    "torus3D.g2o": 24227.05,
    "sphere2500.g2o": 1687.006,
    "intel.g2o": 52.3482,
    "input_M3500_g2o.g2o": 193.862,
}
# Table II of the paper: name, itrRS, itrPS.
PAPER_TABLE_II = {
    "parking-garage.g2o": ("garage", 4, 3),
    "sphere_bignoise_vertex3.g2o": ("sphere_a", 10, 6),
    "torus3D.g2o": ("torus", 8, 27),
}
ACCURACY = 1e-6
LATTICE_SIZES = (100, 250, 500, 1000)


def pose_counts(text: str) -> tuple[int, ...]:
    """``--lattices``: comma-separated pose counts ≥ 2, or ``none``."""
    if text.strip().lower() == "none":
        return ()
    try:
        counts = tuple(int(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated pose counts or 'none', got {text!r}") from None
    if not counts or min(counts) < 2:
        raise argparse.ArgumentTypeError(f"expected pose counts of at least 2, got {text!r}")
    return counts


@dataclass(frozen=True)
class SolveBench:
    """``bench solve``: the folder of g2o files, repeats, whether to run GTSAM, and the ā grid's side."""

    datasets: str = flag(str(DEFAULT_DATASETS_DIR), "--datasets", "folder of .g2o files", metavar="DIR")
    repeats: int = flag(3, "--repeats", "timed runs per method, median reported", parse=positive_int)
    no_gtsam: bool = flag(False, "--no-gtsam", "skip GTSAM even when installed", switch=True)
    grid: int = flag(100, "--grid", "side of the grid graph for the ā timing (100: n = 10⁴)", parse=positive_int)
    lattices: tuple[int, ...] = flag(LATTICE_SIZES, "--lattices", "pose counts of the generated 2-D and 3-D lattice "
                                     "graphs (comma-separated; none: no lattices)", metavar="N,N,…", parse=pose_counts)
    lattice_repeats: int = flag(15, "--lattice-repeats", "timed runs per method on a lattice, median reported",
                                parse=positive_int)


def _peak_reset() -> bool:
    """Reset the kernel's peak-RSS counter of this process (Linux ≥ 4.0); False if unavailable."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def _memory_mib(field: str) -> float:
    """``VmHWM`` (peak since the last reset) or ``VmRSS`` (now) in MiB; ru_maxrss without /proc."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _interleaved(runs: dict[str, Callable[[], Any]], repeat: int) -> dict[str, tuple[Any, float, dict[str, float]]]:
    """Each run ``repeat`` times, round-robin (so a change of machine load hits all alike):
    name → (last result, median wall seconds, {peak, before: resident MiB of its first run,
    cpu: median CPU seconds of the process})."""
    times: dict[str, list[float]] = {name: [] for name in runs}
    cpu: dict[str, list[float]] = {name: [] for name in runs}
    results: dict[str, Any] = {}
    memory: dict[str, dict[str, float]] = {}
    for k in range(repeat):
        for name, fn in runs.items():
            if k == 0:
                before = _memory_mib("VmRSS")
                _peak_reset()
            start, start_cpu = time.perf_counter(), time.process_time()
            results[name] = fn()
            times[name].append(time.perf_counter() - start)
            cpu[name].append(time.process_time() - start_cpu)
            if k == 0:
                memory[name] = {"peak": _memory_mib("VmHWM"), "before": before}
    return {name: (results[name], statistics.median(times[name]), {**memory[name], "cpu": statistics.median(cpu[name])})
            for name in runs}


def gtsam_problem(graph: PoseGraph) -> gtsam.NonlinearFactorGraph:
    """The GTSAM factor graph of ``graph``: isotropic precisions 4κ (rotation), 2τ (translation)."""
    import gtsam

    G = gtsam.NonlinearFactorGraph()
    if graph.dimension == 3:
        for k in range(graph.m):
            model = gtsam.noiseModel.Diagonal.Precisions(
                np.r_[np.full(3, 4.0 * graph.kappa[k]), np.full(3, 2.0 * graph.tau[k])]
            )
            pose3 = gtsam.Pose3(gtsam.Rot3(graph.R[k]), graph.t[k])
            G.add(gtsam.BetweenFactorPose3(int(graph.i[k]), int(graph.j[k]), pose3, model))
        G.add(gtsam.PriorFactorPose3(0, gtsam.Pose3(), gtsam.noiseModel.Diagonal.Variances(np.full(6, 1e-6))))
    else:
        yaw = so2.log(graph.R)
        for k in range(graph.m):
            model = gtsam.noiseModel.Diagonal.Precisions(
                np.array([2.0 * graph.tau[k], 2.0 * graph.tau[k], 4.0 * graph.kappa[k]])
            )
            pose2 = gtsam.Pose2(float(graph.t[k, 0]), float(graph.t[k, 1]), float(yaw[k]))
            G.add(gtsam.BetweenFactorPose2(int(graph.i[k]), int(graph.j[k]), pose2, model))
        G.add(gtsam.PriorFactorPose2(0, gtsam.Pose2(), gtsam.noiseModel.Diagonal.Variances(np.full(3, 1e-6))))
    return G


def gtsam_solve(graph: PoseGraph, G: gtsam.NonlinearFactorGraph) -> tuple[np.ndarray, np.ndarray, int]:
    """GTSAM initialisation + LM (default parameters) → poses (t, R) in pose order, LM iterations."""
    import gtsam

    init = gtsam.InitializePose3.initialize(G) if graph.dimension == 3 else gtsam.lago.initialize(G)
    optimizer = gtsam.LevenbergMarquardtOptimizer(G, init, gtsam.LevenbergMarquardtParams())
    values = optimizer.optimize()
    if graph.dimension == 3:
        poses = gtsam.utilities.extractPose3(values)
        R, t = poses[:, :9].reshape(-1, 3, 3), poses[:, 9:]
    else:
        poses = gtsam.utilities.extractPose2(values)
        R, t = so2.exp(poses[:, 2]), poses[:, :2]
    return np.ascontiguousarray(t), np.ascontiguousarray(R), int(optimizer.iterations())


def bench_file(path: Path, repeat: int, use_gtsam: bool) -> dict[str, Any]:
    """All figures of one dataset."""
    start = time.perf_counter()
    graph = read_g2o(path)
    read_s = time.perf_counter() - start
    return bench_graph(path.name, graph, repeat, use_gtsam, str(path), read_s)


def bench_lattice(n: int, dimension: int, repeat: int, use_gtsam: bool) -> dict[str, Any]:
    """All figures of the lattice graph of ``n`` poses in ``dimension`` (seed 0), which says its shape and noise."""
    shape = lattice_shape(n, dimension)
    start = time.perf_counter()
    graph, _, _ = lattice(n, dimension)
    name = f"lattice-{dimension}d-{'x'.join(map(str, shape))}"
    row = bench_graph(name, graph, repeat, use_gtsam, name, time.perf_counter() - start)
    row["lattice"] = {"shape": list(shape), "seed": 0, "noise_t_m": NOISE_T, "noise_r_deg": NOISE_R_DEG}
    return row


def bench_graph(name: str, graph: PoseGraph, repeat: int, use_gtsam: bool, source: str,
                read_s: float) -> dict[str, Any]:
    """All figures of one graph (``name`` is its row's ``file``; ``read_s`` the time it took to read or make)."""
    row: dict[str, Any] = {"file": name, "dimension": graph.dimension, "n": graph.n, "m": graph.m,
                           "read_s": read_s, "load_average": list(os.getloadavg())}
    runs: dict[str, Callable[[], Any]] = {
        method: functools.partial(solve, graph, method, source=source) for method in ("chordal", "rs", "rs+ps")
    }
    if use_gtsam:
        G = gtsam_problem(graph)
        runs["gtsam"] = lambda: gtsam_solve(graph, G)
    timed = _interleaved(runs, repeat)
    for method in ("chordal", "rs", "rs+ps"):
        solution, seconds, memory = timed[method]
        row[method] = {"time_s": seconds, "cost": solution.cost.total, "iterations": solution.iterations,
                       "converged": solution.converged, "stages_s": solution.time_s,
                       "peak_rss_mib": memory["peak"], "rss_before_mib": memory["before"], "cpu_s": memory["cpu"]}
    eq52 = solve(graph, "rs+ps", lever=LEVER_MEASUREMENT, source=source)
    row["rs+ps_eq52"] = {"time_s": eq52.time_s["total"], "cost": eq52.cost.total, "iterations": eq52.iterations,
                         "converged": eq52.converged}
    if name in PAPER_TABLE_II:
        paper, itr_rs, itr_ps = PAPER_TABLE_II[name]
        row["paper_table_ii"] = {"name": paper, "iterations": {"rs": itr_rs, "ps": itr_ps}}
    cost = row["rs+ps"]["cost"]
    best = README_BEST.get(name)
    row["readme_best"] = best
    row["meets_readme_best"] = None if best is None else bool(cost <= best * (1 + ACCURACY))
    if use_gtsam:
        (t, R, iterations), seconds, memory = timed["gtsam"]
        gtsam_cost = sesync_cost(graph, t, R).total
        row["gtsam"] = {"time_s": seconds, "cost": gtsam_cost, "iterations": iterations,
                        "peak_rss_mib": memory["peak"], "rss_before_mib": memory["before"], "cpu_s": memory["cpu"]}
        row["ratio_time_rsps_over_gtsam"] = row["rs+ps"]["time_s"] / seconds
        row["ratio_cpu_rsps_over_gtsam"] = row["rs+ps"]["cpu_s"] / memory["cpu"]
        row["rsps_cost_le_gtsam"] = bool(cost <= gtsam_cost * (1 + ACCURACY))
    mark = time.perf_counter()
    structure = structural_parameter(graph)
    row["abar"] = {"value": structure.abar, "time_s": time.perf_counter() - mark}
    return row


def grid_structure(side: int) -> dict[str, Any]:
    """ā (47) of a side×side grid graph, and its time."""
    index = np.arange(side * side).reshape(side, side)
    i = np.concatenate([index[:, :-1].ravel(), index[:-1, :].ravel()])
    j = np.concatenate([index[:, 1:].ravel(), index[1:, :].ravel()])
    m = i.size
    graph = PoseGraph(3, side * side, i, j, np.zeros((m, 3)), np.broadcast_to(np.eye(3), (m, 3, 3)).copy(),
                      np.ones(m), np.ones(m))
    start = time.perf_counter()
    structure = structural_parameter(graph)
    return {"n": graph.n, "m": m, "abar": structure.abar, "time_s": time.perf_counter() - start}


def _memory(run: dict[str, Any]) -> str:
    """Peak resident MiB and, in parentheses, its increase over the resident size before."""
    return f"{run['peak_rss_mib']:.0f} (+{run['peak_rss_mib'] - run['rss_before_mib']:.0f})"


def table(rows: list[dict[str, Any]]) -> str:
    """The markdown table of docs/solvers.md."""
    columns = ("file", "n", "m", "chordal s", "RS s", "RS+PS s", "GTSAM s", "RS+PS/GTSAM", "CPU RS+PS/GTSAM",
               "f RS+PS", "f GTSAM", "README best", "itrRS+itrPS", "with (52)", "paper",
               "peak MiB (+increase) RS+PS / GTSAM", "load")
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        g = r.get("gtsam")
        it, eq = r["rs+ps"]["iterations"], r["rs+ps_eq52"]["iterations"]
        paper = r.get("paper_table_ii")
        cells = [
            r["file"], str(r["n"]), str(r["m"]),
            f"{r['chordal']['time_s']:.3f}", f"{r['rs']['time_s']:.3f}", f"{r['rs+ps']['time_s']:.3f}",
            f"{g['time_s']:.3f}" if g else "–",
            f"{r['ratio_time_rsps_over_gtsam']:.2f}" if g else "–",
            f"{r['ratio_cpu_rsps_over_gtsam']:.2f}" if g else "–",
            f"{r['rs+ps']['cost']:.10g}", f"{g['cost']:.10g}" if g else "–",
            "–" if r["readme_best"] is None else str(r["readme_best"]),
            f"{it['rs']}+{it['ps']}", f"{eq['rs']}+{eq['ps']}",
            f"{paper['iterations']['rs']}+{paper['iterations']['ps']}" if paper else "–",
            _memory(r["rs+ps"]) + "/" + (_memory(g) if g else "–"),
            f"{r['load_average'][0]:.1f}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def bench_solve(options: SolveBench, progress: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Every g2o file of the folder (:func:`bench_file`), the lattices (:func:`bench_lattice`, 2-D then
    3-D) and the ā timing of a grid; ``progress(row)`` after each graph (its time and cost figures)."""
    folder = Path(options.datasets)
    files = sorted(folder.glob("*.g2o")) if folder.is_dir() else []
    if not files:
        raise SwarmposeError(f"no .g2o files in {folder}")
    use_gtsam = not options.no_gtsam and importlib.util.find_spec("gtsam") is not None
    load_start = list(os.getloadavg())
    runs: list[Callable[[], dict[str, Any]]] = [functools.partial(bench_file, path, options.repeats, use_gtsam)
                                                for path in files]
    runs += [functools.partial(bench_lattice, n, d, options.lattice_repeats, use_gtsam)
             for d in (2, 3) for n in options.lattices]
    rows = []
    for run in runs:
        rows.append(run())
        if progress is not None:
            progress({"file": rows[-1]["file"], "rs+ps_s": rows[-1]["rs+ps"]["time_s"],
                      "cost": rows[-1]["rs+ps"]["cost"], "gtsam_s": rows[-1].get("gtsam", {}).get("time_s")})
    return {"repeats": options.repeats, "gtsam": use_gtsam, "peak_rss_per_run": _peak_reset(),
            "datasets": rows[: len(files)], "structure_grid": grid_structure(options.grid),
            "lattice_repeats": options.lattice_repeats, "lattices": rows[len(files) :],
            "load_average": {"start": load_start, "end": list(os.getloadavg())}}
