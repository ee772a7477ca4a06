"""``swarmpose solve FILE.g2o``: the centralized reference solvers of the Gauss–Newton PGO paper.

Chordal initialisation, RS (Algorithm 1) and PS (Algorithm 2) on a g2o or TORO file (EDGE_SE3:QUAT,
EDGE_SE2, EDGE3 or EDGE2), optionally the structural parameter ā; writes the optimised poses as g2o (VERTEX lines
+ the original edges) and as a TUM trajectory, and a JSON report.  See ``docs/solvers.md``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.pgo.cost import FULL, ISOTROPIC
from swarmpose.pgo.linearise import LEVER_ESTIMATE, LEVER_MEASUREMENT
from swarmpose.pgo.pipeline import INITS, METHODS, Solution, solve
from swarmpose.pgo.ps import COST_THRESHOLD
from swarmpose.pgo.robust import LOSSES, RobustOptions, RobustSolution, inlier_graph, solve_robust
from swarmpose.pgo.rs import DELTA_THRESHOLD, MAX_ITERATIONS
from swarmpose.pgo.structure import structural_parameter
from swarmpose.problem.graph import PoseGraph
from swarmpose.runtime.arguments import non_negative, output_file, positive, positive_int
from swarmpose.tools.commands.observe import text_printer, write_report
from swarmpose.tools.evaluation.truth import Truth, absolute_pose_error, truth_for_graph
from swarmpose.tools.formats.g2o import read_g2o, write_g2o
from swarmpose.tools.formats.trajectory import write_tum
from swarmpose.tools.progress import Progress


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "solve",
        help="centralized PGO of a g2o file: chordal, RS, RS+PS (Gauss–Newton PGO paper)",
        description="Solve a pose graph with the chordal initialisation, RS (Algorithm 1) and/or PS (Algorithm 2). "
        "Costs are f = Σ κ‖R_j − R_i R̃‖²_F + τ‖t_j − t_i − R_i t̃‖² (SE-Sync convention).",
    )
    p.add_argument("file", help="g2o or TORO file (EDGE_SE3:QUAT, EDGE_SE2, EDGE3 or EDGE2)")
    p.add_argument("--method", choices=METHODS, default="rs+ps", help="what to run (default: rs+ps)")
    p.add_argument("--init", choices=INITS, default="chordal",
                   help="start of RS/PS: chordal, or the file's VERTEX lines")
    p.add_argument(
        "--information", choices=(ISOTROPIC, FULL), default=ISOTROPIC,
        help="isotropic: SE-Sync scalar weights, minimises f (default); full: the 6×6/3×3 information (Appendix A)",
    )
    p.add_argument("--out", metavar="SOL.g2o", type=output_file,
                   help="write the solution: VERTEX lines and the original edges")
    p.add_argument("--tum", metavar="TRAJ.txt", type=output_file,
                   help="write the solution as a TUM trajectory (stamp tx ty tz qx qy qz qw; stamps: the vertex ids, "
                        "or those of a --truth TUM file matched by order)")
    p.add_argument("--truth", metavar="FILE", default=None,
                   help="ground truth (TUM or KITTI trajectory): the report gains 'ape', the absolute pose error "
                        "after a rigid alignment, as evo_ape --align")
    p.add_argument("--json", metavar="PATH", type=output_file,
                   help="write the report as JSON to PATH (- for standard output)")
    p.add_argument("--quiet", action="store_true", help="no progress on standard error")
    p.add_argument(
        "--structure", nargs="?", const="equal", choices=("equal", "weighted"),
        help="also compute the structural parameter ā: equal weights (47, default) or κ weights (46)",
    )
    p.add_argument("--max-iterations", type=positive_int, default=MAX_ITERATIONS, help="itr_max of RS and PS (100)")
    p.add_argument("--delta-threshold", type=non_negative, default=DELTA_THRESHOLD, help="δ_th of RS and PS (1e-7)")
    p.add_argument("--cost-threshold", type=non_negative, default=COST_THRESHOLD, help="cost_th of PS (1e-7)")
    p.add_argument(
        "--lever", choices=(LEVER_ESTIMATE, LEVER_MEASUREMENT), default=LEVER_ESTIMATE,
        help="PS linearisation of the translation term: estimate (of eq. 10, default) "
             "or measurement (eq. 52 as printed)",
    )
    p.add_argument("--robust", choices=LOSSES, default=None,
                   help="reject wrong measurements: graduated non-convexity around RS+PS with the truncated-least-"
                        "squares or Geman–McClure loss (docs/robust.md); the report gains 'rejected' and 'weights', "
                        "--out writes the inlier graph")
    p.add_argument("--threshold", type=positive, default=None, metavar="C2",
                   help="--robust: the largest inlier residual c̄² of a measurement's objective term (default: the "
                        "χ² 0.99 quantile, 11.34 in 2-D, 16.81 in 3-D)")
    p.add_argument("--trust-odometry", action="store_true",
                   help="--robust: odometry (consecutive vertex ids) is never rejected")
    p.set_defaults(func=run)


def report(graph: PoseGraph, solution: Solution, source: str, read_s: float) -> dict:
    """The JSON report of one run."""
    out = {
        "file": source,
        "method": solution.method,
        "init": solution.init,
        "information": solution.information,
        "dimension": graph.dimension,
        "n": graph.n,
        "m": graph.m,
        "cost": solution.cost.total,
        "cost_rotation": solution.cost.rotation,
        "cost_translation": solution.cost.translation,
        "initial_cost": solution.initial_cost.total,
        "iterations": dict(solution.iterations),
        "time_s": {"read": read_s, **solution.time_s},
        "converged": solution.converged,
    }
    if solution.information == FULL:
        out["cost_cross"] = solution.cost.cross
        out["cost_sesync"] = solution.sesync.total
    return out


def _robust_options(args: argparse.Namespace) -> RobustOptions | None:
    """The robust solve asked for, or ``None``; refuses its flags without ``--robust`` or with another
    method than chordal + RS + PS."""
    if args.robust is None:
        if args.threshold is not None or args.trust_odometry:
            raise SwarmposeError("--threshold and --trust-odometry go with --robust gnc-tls|gnc-gm")
        return None
    if args.method != "rs+ps" or args.init != "chordal":
        raise SwarmposeError("--robust runs chordal + RS + PS (the default --method and --init)")
    return RobustOptions(loss=args.robust, threshold=args.threshold, trust_odometry=args.trust_odometry)


def _solve(args: argparse.Namespace, graph: PoseGraph) -> tuple[Solution, RobustSolution | None]:
    """The plain or (``--robust``) the robust solve; the robust result as well."""
    robust = _robust_options(args)
    if robust is None:
        return solve(graph, args.method, args.init, args.information, args.delta_threshold, args.cost_threshold,
                     args.max_iterations, args.lever, source=args.file), None
    fit = solve_robust(graph, robust, args.information, args.delta_threshold, args.cost_threshold,
                       args.max_iterations, args.lever, source=args.file)
    return fit.solution, fit


def robust_report(graph: PoseGraph, fit: RobustSolution, trust_odometry: bool) -> dict[str, Any]:
    """The report's robust keys: ``rejected`` (k: index among the file's EDGE lines, vertex ids),
    ``weights`` (every measurement's, in file order) and ``robust`` (loss, c̄², GNC's counters)."""
    ids = np.arange(graph.n) if graph.ids is None else graph.ids
    rejected = [{"edge": int(k), "from": int(ids[graph.i[k]]), "to": int(ids[graph.j[k]]),
                 "weight": float(fit.weights[k])} for k in fit.rejected]
    return {"robust": {"loss": fit.loss, "threshold": fit.threshold, "trust_odometry": trust_odometry,
                       "updates": fit.updates, "mu": fit.mu, "converged": fit.converged},
            "rejected": rejected, "weights": fit.weights.tolist()}


def _write(path: str, writer: Callable[..., object], *args: Any) -> None:
    try:
        writer(path, *args)
    except OSError as exc:
        raise SwarmposeError(f"cannot write {path}: {exc.strerror}") from None


def run(args: argparse.Namespace) -> int:
    progress = Progress(quiet=args.quiet)
    progress.update(f"reading {args.file}", force=True)
    start = time.perf_counter()
    graph = read_g2o(args.file)
    read_s = time.perf_counter() - start
    truth = truth_for_graph(args.truth, graph) if args.truth else None
    progress.update(f"solving {args.file} (n = {graph.n}, m = {graph.m}): {args.method} from {args.init}", force=True)
    try:
        solution, fit = _solve(args, graph)
    finally:
        progress.close()
    say = text_printer(args)
    out = report(graph, solution, args.file, read_s)
    if fit is not None:
        out.update(robust_report(graph, fit, args.trust_odometry))
        say(f"  robust ({fit.loss}, c̄² = {fit.threshold:.6g}): rejected {len(fit.rejected)} of {graph.m} "
            f"measurements after {fit.updates} weight updates")
        graph = inlier_graph(graph, fit.rejected)
    name = "f" if solution.information == ISOTROPIC else "F"
    say(f"{args.file}: {graph.dimension}-D, n={graph.n}, m={graph.m}, {solution.method} from {solution.init}")
    say(
        f"  {name} = {solution.cost.total:.10g} (rotation {solution.cost.rotation:.6g}, translation "
        f"{solution.cost.translation:.6g}); start {solution.initial_cost.total:.6g}"
        + (f"; f = {solution.sesync.total:.10g}" if solution.information == FULL else "")
    )
    state = "converged" if solution.converged else "stopped at itr_max"
    say(f"  iterations: rs {solution.iterations['rs']}, ps {solution.iterations['ps']} ({state})")
    times = out["time_s"]
    say("  time: " + ", ".join(f"{k} {v:.3f} s" for k, v in times.items()))
    if args.structure:
        out["structure"] = _structure(graph, args.structure, say)
    if truth is not None:
        out["ape"] = {"truth": args.truth, **absolute_pose_error((truth.t, truth.R), (solution.t, solution.R))}
        ape = out["ape"]
        say(f"  error to {args.truth} (aligned, as evo_ape --align): translation RMS "
            f"{ape['translation_m']['rms']:.4g} m, rotation RMS {ape['rotation_deg']['rms']:.4g}°")
    _write_files(args, graph, solution, truth, say)
    if args.json:
        _write(args.json, write_report, out)
    return 0


def _structure(graph: PoseGraph, weights: str, say: Callable[..., None]) -> dict[str, Any]:
    """The structural parameter ā (46)/(47) of ``graph``, printed and as the report's ``structure``."""
    mark = time.perf_counter()
    structure = structural_parameter(graph, None if weights == "equal" else graph.kappa)
    seconds = time.perf_counter() - mark
    vertex = int(structure.vertex if graph.ids is None else graph.ids[structure.vertex])
    label = "equal weights, (47)" if structure.weights == "equal" else "κ weights, (46)"
    say(f"  structure: ā = {structure.abar:.6g} ({label}; at vertex {vertex}; {seconds:.3f} s)")
    return {"abar": structure.abar, "vertex": vertex, "weights": structure.weights, "time_s": seconds}


def _write_files(args: argparse.Namespace, graph: PoseGraph, solution: Solution, truth: Truth | None,
                 say: Callable[..., None]) -> None:
    """``--out`` and ``--tum`` (stamped with the vertex ids, or the truth file's stamps)."""
    if args.out:
        _write(args.out, write_g2o, graph, solution.t, solution.R)
        say(f"  wrote {args.out}")
    if args.tum:
        ids = np.arange(graph.n) if graph.ids is None else graph.ids
        _write(args.tum, write_tum, ids if truth is None else truth.stamps, solution.t, solution.R)
        say(f"  wrote {args.tum}")
