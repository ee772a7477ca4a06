"""``swarmpose bench …``: benchmarks that write JSON (each one a library function of :mod:`swarmpose.tools.bench`)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from typing import Any

from swarmpose.errors import SwarmposeError
from swarmpose.files import write_atomically
from swarmpose.runtime.arguments import output_file
from swarmpose.runtime.flags import add_flags, from_namespace
from swarmpose.tools.bench.agent import AgentBench, bench_agent
from swarmpose.tools.bench.distributed import DistributedBench, bench_distributed
from swarmpose.tools.bench.faults import FaultsBench, bench_faults
from swarmpose.tools.bench.robust import RobustBench, bench_robust
from swarmpose.tools.bench.robust import table as robust_table
from swarmpose.tools.bench.robust_consensus import RobustConsensusBench, bench_robust_consensus
from swarmpose.tools.bench.robust_consensus import table as robust_consensus_table
from swarmpose.tools.bench.runtime import RuntimeBench, bench_runtime
from swarmpose.tools.bench.simulate import STUDIES, SimulateBench, bench_simulate
from swarmpose.tools.bench.soak import SoakBench, bench_soak
from swarmpose.tools.bench.solve import SolveBench, bench_solve, table
from swarmpose.tools.bench.tls import TlsBench, bench_tls


def _progress(row: dict[str, Any]) -> None:
    """One JSON line per finished case, on stderr (the document goes to --json or stdout)."""
    print(json.dumps(row)[:600], file=sys.stderr, flush=True)


def _emit(doc: Any, path: str | None, indent: int = 2) -> None:
    text = json.dumps(doc, indent=indent)
    if path:
        write_atomically(path, text + "\n")
    else:
        print(text)


def _team_bench(name: str, help: str, options: type, run: Callable[..., dict[str, Any]],
                ok: Callable[[dict[str, Any]], bool]) -> Callable[[argparse._SubParsersAction], None]:
    """A benchmark of real teams: its flags, then ``run(options, progress)``, JSON out, exit 0 if ``ok``.
    Flags whose values conflict (the options refuse them) are a usage error, before any work."""

    def register(sub: argparse._SubParsersAction) -> None:
        p = sub.add_parser(name, help=help)
        add_flags(p, options)
        p.add_argument("--json", default=None, metavar="PATH", type=output_file,
                       help="write the figures as JSON (default: standard output)")

        def execute(args: argparse.Namespace) -> int:
            try:
                chosen: Any = from_namespace(options, args)
            except SwarmposeError as exc:
                p.error(str(exc))
            doc = run(chosen, _progress)
            _emit(doc, args.json)
            return 0 if ok(doc) else 1

        p.set_defaults(func=execute)

    return register


def _all_converged(doc: dict[str, Any]) -> bool:
    return all(r["converged"] for r in doc["results"])


TEAM_BENCHES = (
    _team_bench("runtime", "agent processes over Zenoh: time to converge, messages, CPU, memory", RuntimeBench,
                bench_runtime, _all_converged),
    _team_bench("faults", "time to converge under loss, delay, crashes and a router restart", FaultsBench,
                bench_faults, _all_converged),
    _team_bench("distributed", "gauss-newton agent processes on benchmark graphs and small teams", DistributedBench,
                bench_distributed, lambda doc: True),
    _team_bench("agent", "CPU per iteration of one consensus agent: in process (old path vs new) and in a real team",
                AgentBench, bench_agent, lambda doc: True),
    _team_bench("tls", "time to converge and messages/s with and without TLS, auth and ACL", TlsBench, bench_tls,
                lambda doc: all(r["converged"] for rows in doc["runs"].values() for r in rows)),
    _team_bench("soak", "a team under chaos for minutes: recovery after every fault, RSS, fds and threads of "
                "every process, orphans", SoakBench, bench_soak, lambda doc: bool(doc["ok"])),
)


def _write_json(doc: Any, path: str | None, indent: int = 2) -> None:
    """``--json PATH``: the document written atomically, and said so (nothing without a path)."""
    if path:
        write_atomically(path, json.dumps(doc, indent=indent) + "\n")
        print(f"wrote {path}")


def _simulate(args: argparse.Namespace) -> int:
    doc = bench_simulate(args.study, from_namespace(SimulateBench, args))
    if args.study == "scale":
        for r in doc["runs"]:
            print(f"{r['mode']:>11}: {'converged' if r['converged'] else 'NOT converged'} to {r['distance']:.2e} "
                  f"in {r['iterations']} iterations, {r['seconds']:.1f} s (setup {r['setup_seconds']:.1f} s; "
                  f"ε = {r['step_size']:.4g}, λ₂ = {r['lambda2']:.3g}, λmax = {r['lambda_max']:.3g}, "
                  f"predicted ≈ {r['predicted_iterations']:.0f})")
    else:
        print("noise  orientations  x̂(0)   converged  rot°    trans m  rel-rot°  meas rel-rot°")
        for r in doc:
            print(f"{r['noise']:<6} {r['orientations']:<13} {r['initial_x']:<6} {r['converged']:>9}  "
                  f"{r['rotation_deg']:<7.3g} {r['translation_m']:<8.3g} {r['relative_rotation_deg']:<9.3g} "
                  f"{r['measurement_relative_rotation_deg']:.3g}")
    if args.json:
        write_atomically(args.json, json.dumps(doc, indent=1) + "\n")
    return 0


def _solve(args: argparse.Namespace) -> int:
    doc = bench_solve(from_namespace(SolveBench, args), progress=_progress)
    grid = doc["structure_grid"]
    print(table(doc["datasets"] + doc["lattices"]))
    load = doc["load_average"]
    print(f"load average (1, 5, 15 min): {', '.join(f'{x:.1f}' for x in load['start'])} at the start, "
          f"{', '.join(f'{x:.1f}' for x in load['end'])} at the end")
    print(f"ā (47) of a {args.grid}×{args.grid} grid (n = {grid['n']}): {grid['abar']:.6g} in {grid['time_s']:.3f} s")
    _write_json(doc, args.json)
    return 0


def _robust(args: argparse.Namespace) -> int:
    doc = bench_robust(from_namespace(RobustBench, args), progress=_progress)
    print(robust_table(doc["cases"]))
    _write_json(doc, args.json)
    return 0


def _robust_consensus(args: argparse.Namespace) -> int:
    doc = bench_robust_consensus(from_namespace(RobustConsensusBench, args), progress=_progress)
    print(robust_consensus_table(doc))
    _write_json(doc, args.json, indent=1)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("bench", help="run a benchmark and write its figures as JSON")
    bench_sub = parser.add_subparsers(dest="bench", metavar="BENCHMARK", required=True)
    for add in TEAM_BENCHES:
        add(bench_sub)
    sim = bench_sub.add_parser("simulate", help="consensus simulator: 1000-agent scale run, or error-to-truth table")
    sim.add_argument("study", choices=STUDIES, help="scale: the large synchronous runs; accuracy: error to truth")
    add_flags(sim, SimulateBench)
    sim.add_argument("--json", default=None, metavar="PATH", type=output_file, help="write the figures as JSON")
    sim.set_defaults(func=_simulate)
    solve = bench_sub.add_parser("solve", help="centralized solvers (chordal, RS, RS+PS) against GTSAM on g2o datasets "
                                                        "and generated lattices")
    add_flags(solve, SolveBench)
    solve.add_argument("--json", default=None, metavar="PATH", type=output_file, help="write the figures as JSON")
    solve.set_defaults(func=_solve)
    robust = bench_sub.add_parser("robust", help="GNC-TLS around RS+PS against GTSAM's GncLMOptimizer and plain RS+PS "
                                  "on g2o datasets with seeded outliers")
    add_flags(robust, RobustBench)
    robust.add_argument("--json", default=None, metavar="PATH", type=output_file, help="write the figures as JSON")
    robust.set_defaults(func=_robust)
    rcons = bench_sub.add_parser("robust-consensus", help="consensus law with wrong edges: equilibrium displacement, "
                                 "pairwise and residual statistics, the --robust pairwise rule's precision/recall")
    add_flags(rcons, RobustConsensusBench)
    rcons.add_argument("--json", default=None, metavar="PATH", type=output_file, help="write the figures as JSON")
    rcons.set_defaults(func=_robust_consensus)
