"""``swarmpose scenario make|from-g2o|split|perturb|corrupt``: write scenario, per-agent and g2o files."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from swarmpose.errors import InputError, SwarmposeError
from swarmpose.files import write_atomically
from swarmpose.pgo.cost import sesync_cost
from swarmpose.problem.scenario import load_scenario, save_scenario
from swarmpose.runtime.arguments import (
    non_negative,
    non_negative_int,
    output_dir,
    output_file,
    output_file_ending,
    positive,
    positive_int,
    probability,
)
from swarmpose.tools.formats.g2o import read_g2o, write_g2o
from swarmpose.tools.formats.trajectory import write_tum
from swarmpose.tools.scenarios import generators
from swarmpose.tools.scenarios.corrupt import corrupt, corrupt_scenario
from swarmpose.tools.scenarios.perturb import perturb
from swarmpose.tools.scenarios.split import split_scenario

PERTURB_HELP = """Write a noisy variant of a pose graph for the Gauss–Newton paper's experiments.

* --eta η [--reference SOL.g2o]: the paper's (58)/(59), the measurement noise relative to a
  reference solution scaled by η (the reference defaults to this file's RS+PS solution);
* --rot-noise-deg D --trans-noise σ [--reference SOL.g2o] [--seed S]: isotropic rotation noise
  (per-axis std D degrees, random axes) and Gaussian translation noise (std σ) on the reference's
  noise-free measurements, or on the file's own without --reference (Appendix I); the weights
  follow the noise (--weights noise, default) or stay (--weights keep).

The output holds the new edges and a VERTEX guess chained along them (odometry first)."""


CORRUPT_HELP = """Write a variant of a pose graph with wrong loop closures (for tests and benchmarks).

round(FRACTION × the non-odometry measurements) — odometry joins consecutive vertex ids — are
replaced (default) or, with --add, joined by as many new measurements between random pose pairs;
each gets a rotation uniform on SO(d) and a translation uniform within the graph's extent
(docs/robust.md).  OUT.outliers.json lists them ({"edge": index among the EDGE lines or
measurements, "from", "to", "change": "replaced" | "added"}); no estimator reads it."""


def _add_noise_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--noise-t", type=non_negative, default=generators.PAPER_NOISE_T, metavar="SIGMA",
                   help="translation noise std per axis, metres (default √0.1, the paper's 0.1·I m²)")
    p.add_argument("--noise-r", type=non_negative, default=generators.PAPER_NOISE_R_DEG, metavar="DEG",
                   help="rotation noise std per axis, degrees (default √10, the paper's 10·I deg²)")


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("scenario", help="make, convert and transform scenario files")
    scen = parser.add_subparsers(dest="scenario_command", metavar="ACTION", required=True)

    make = scen.add_parser("make", help="generate a seeded scenario")
    make.add_argument("kind", choices=["paper-ring", "grid", "random-geometric"], help="the generator")
    make.add_argument("--agents", type=positive_int, default=5,
                      help="number of agents (grid: width×height from --width/--height)")
    make.add_argument("--width", type=positive_int, default=None, help="grid width (default: √agents rounded)")
    make.add_argument("--height", type=positive_int, default=None, help="grid height (default: agents / width)")
    make.add_argument("--radius", type=positive, default=None, help="random-geometric connection radius, metres")
    make.add_argument("--seed", type=non_negative_int, default=0,
                      help="seed of every random draw (a seed reproduces the file)")
    make.add_argument("--dimension", type=int, choices=[2, 3], default=3, help="3-D, or the planar (yaw) variant")
    make.add_argument("--spread", type=non_negative, default=None, metavar="DEG",
                      help="orientations within DEG of a common frame (default: uniform on SO(3))")
    _add_noise_options(make)
    make.add_argument("--out", required=True, type=output_file, help="scenario file to write")
    make.set_defaults(func=_make)

    conv = scen.add_parser("from-g2o", help="a scenario from a g2o file (one agent per vertex, or --agents K blocks)")
    conv.add_argument("file", help="g2o file")
    conv.add_argument("--agents", type=positive_int, default=None, metavar="K",
                      help="split the poses into K contiguous blocks, one robot-trajectory agent each")
    conv.add_argument("--truth", default=None, metavar="FILE",
                      help="ground truth of the poses: a TUM or KITTI trajectory (by pose id when its stamps are the "
                           "vertex ids, else line k is the k-th vertex)")
    conv.add_argument("--out", required=True, type=output_file, help="scenario file to write")
    conv.set_defaults(func=_from_g2o)

    truth = scen.add_parser("truth", help="write a scenario's ground truth as a TUM trajectory and/or a g2o graph")
    truth.add_argument("scenario", help="scenario .json file with truth")
    truth.add_argument("--tum", default=None, metavar="TRUTH.txt", type=output_file,
                       help="the truth as a TUM trajectory, stamped with the pose ids (what --tum of a run writes, so "
                            "evo_ape associates the two)")
    truth.add_argument("--out", default=None, metavar="TRUTH.g2o", type=output_file_ending(".g2o"),
                       help="the measurements with the truth as VERTEX lines")
    truth.set_defaults(func=_truth)

    split = scen.add_parser("split", help="write one per-agent file (what that agent knows) per agent")
    split.add_argument("scenario", help="scenario .json file")
    split.add_argument("--out-dir", required=True, metavar="DIR", type=output_dir,
                       help="folder for the agent-<id>.json files (made if needed)")
    split.set_defaults(func=_split)

    p = scen.add_parser("perturb", help="write a noisy variant of a g2o file (η-scaling (58)/(59), or isotropic noise)",
                        description=PERTURB_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", help="g2o file to perturb")
    p.add_argument("--out", required=True, metavar="NOISY.g2o", type=output_file, help="where to write the noisy graph")
    p.add_argument("--reference", metavar="SOL.g2o", help="reference solution (VERTEX lines, same vertex ids)")
    p.add_argument("--eta", type=non_negative, help="noise factor η of (58)/(59)")
    p.add_argument("--rot-noise-deg", type=non_negative, metavar="D",
                   help="per-axis std of the rotation noise, degrees")
    p.add_argument("--trans-noise", type=non_negative, metavar="SIGMA", help="std of the translation noise, per axis")
    p.add_argument("--seed", type=non_negative_int, default=0, help="random seed of the isotropic noise (default 0)")
    p.add_argument("--weights", choices=("noise", "keep"), default="noise",
                   help="isotropic noise: information from the noise levels (default) or the file's")
    p.set_defaults(func=_perturb)

    _register_corrupt(scen)


def _register_corrupt(scen: argparse._SubParsersAction) -> None:
    """``scenario corrupt``: its flags."""
    c = scen.add_parser("corrupt", help="replace or add a seeded fraction of loop closures with random relative poses",
                        description=CORRUPT_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    c.add_argument("file", help="g2o file, or scenario .json file")
    c.add_argument("--outliers", required=True, type=probability, metavar="FRACTION",
                   help="fraction of the non-odometry measurements to corrupt, in [0, 1]")
    c.add_argument("--seed", type=non_negative_int, default=0,
                   help="random seed (a seed reproduces the file; default 0)")
    c.add_argument("--add", action="store_true",
                   help="add that many outliers between random poses instead of replacing measurements")
    c.add_argument("--out", required=True, type=output_file, metavar="OUT",
                   help="the corrupted graph (same format as the input); the outliers go to OUT.outliers.json")
    c.set_defaults(func=_corrupt)


def _make(args: argparse.Namespace) -> int:
    common = {"seed": args.seed, "noise_t": args.noise_t, "noise_r_deg": args.noise_r,
              "dimension": args.dimension, "spread_deg": args.spread}
    if args.kind == "paper-ring":
        scenario = generators.paper_ring(args.agents, **common)
    elif args.kind == "grid":
        width = args.width or max(1, round(args.agents**0.5))
        height = args.height or max(1, args.agents // width)
        scenario = generators.grid(width, height, **common)
    else:
        scenario = generators.random_geometric(args.agents, radius=args.radius, **common)
    save_scenario(scenario, args.out)
    print(f"wrote {args.out}: {scenario.name}, {scenario.n} agents, {len(scenario.edges)} edges, "
          f"{scenario.measurements.m} measurements")
    return 0


def _from_g2o(args: argparse.Namespace) -> int:
    if args.agents is not None and args.agents < 1:
        raise SwarmposeError("--agents must be at least 1")
    scenario = generators.from_g2o(args.file, args.agents, truth=args.truth)
    save_scenario(scenario, args.out)
    agents = scenario.n if scenario.owner is None else args.agents
    truth = f", truth from {args.truth}" if args.truth else ""
    print(f"wrote {args.out}: {scenario.name}, {scenario.n} poses, {agents} agents, "
          f"{scenario.measurements.m} measurements{truth}")
    return 0


def _truth(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if scenario.truth_t is None or scenario.truth_R is None:
        raise InputError(args.scenario, None, "truth: the scenario has none")
    if not (args.tum or args.out):
        raise SwarmposeError("give --tum TRUTH.txt and/or --out TRUTH.g2o")
    if args.tum:
        write_tum(args.tum, np.arange(scenario.n), scenario.truth_t, scenario.truth_R)
        print(f"wrote {args.tum}: the truth of {scenario.n} poses (TUM, stamped with the pose ids)")
    if args.out:
        write_g2o(args.out, scenario.measurements, scenario.truth_t, scenario.truth_R)
        print(f"wrote {args.out}: {scenario.measurements.m} measurements, the truth as VERTEX lines")
    return 0


def _split(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    written = split_scenario(scenario, args.out_dir)
    print(f"wrote {len(written)} agent files to {args.out_dir} ({scenario.name}, ids {scenario.agents()[0]}.."
          f"{scenario.agents()[-1]})")
    return 0


def _perturb(args: argparse.Namespace) -> int:
    graph = read_g2o(args.file)
    noisy, what = perturb(graph, eta=args.eta, rotation_deg=args.rot_noise_deg, translation=args.trans_noise,
                          reference=args.reference, seed=args.seed, noise_weights=args.weights == "noise",
                          source=args.file)
    try:
        write_g2o(args.out, noisy)
    except OSError as exc:
        raise SwarmposeError(f"cannot write {args.out}: {exc.strerror}") from None
    # perturb chains a VERTEX guess along the new measurements
    assert noisy.initial_t is not None and noisy.initial_R is not None
    guess = sesync_cost(noisy, noisy.initial_t, noisy.initial_R).total
    print(f"wrote {args.out}: {noisy.m} measurements of {args.file} with noise {what}; "
          f"f at the chained guess {guess:.6g}")
    return 0


def outliers_path(out: str) -> Path:
    """The side file of ``scenario corrupt --out OUT``: ``OUT.outliers.json`` (OUT without its suffix)."""
    return Path(out).with_suffix(".outliers.json")


def _corrupt(args: argparse.Namespace) -> int:
    scenario_input = Path(args.file).suffix.lower() == ".json"
    if scenario_input:
        scenario, outliers = corrupt_scenario(load_scenario(args.file), args.outliers, args.seed, args.add)
        m = scenario.measurements.m
    else:
        result = corrupt(read_g2o(args.file), args.outliers, args.seed, args.add)
        outliers, m = result.outliers, result.graph.m
    side = outliers_path(args.out)
    doc = {"source": args.file, "fraction": args.outliers, "seed": args.seed,
           "mode": "added" if args.add else "replaced", "edges": m, "outliers": outliers}
    try:
        if scenario_input:
            save_scenario(scenario, args.out)
        else:
            write_g2o(args.out, result.graph)
        write_atomically(side, json.dumps(doc, indent=1) + "\n")
    except OSError as exc:
        raise SwarmposeError(f"cannot write {exc.filename}: {exc.strerror}") from None
    print(f"wrote {args.out}: {len(outliers)} of {m} measurements of {args.file} are outliers "
          f"({doc['mode']}, seed {args.seed}); their list: {side}")
    return 0
