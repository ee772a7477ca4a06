"""``swarmpose scenario make|from-g2o|…``: write scenario files."""

from __future__ import annotations

import argparse
import importlib

from swarmpose.errors import SwarmposeError
from swarmpose.problem.scenario import save_scenario
from swarmpose.tools.scenarios import generators

# Further ``scenario`` subcommands, each a module with ``register(scenario_subparsers)``.
EXTRA_MODULES: tuple[str, ...] = ("swarmpose.tools.commands.split", "swarmpose.tools.commands.perturb")


def _add_noise_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--noise-t", type=float, default=generators.PAPER_NOISE_T, metavar="SIGMA",
                   help="translation noise std per axis, metres (default √0.1, the paper's 0.1·I m²)")
    p.add_argument("--noise-r", type=float, default=generators.PAPER_NOISE_R_DEG, metavar="DEG",
                   help="rotation noise std per axis, degrees (default √10, the paper's 10·I deg²)")


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("scenario", help="make, convert and transform scenario files")
    scen = parser.add_subparsers(dest="scenario_command", metavar="ACTION", required=True)

    make = scen.add_parser("make", help="generate a seeded scenario")
    make.add_argument("kind", choices=["paper-ring", "grid", "random-geometric"])
    make.add_argument("--agents", type=int, default=5, help="number of agents (grid: width×height from --width/--height)")
    make.add_argument("--width", type=int, default=None, help="grid width (default: √agents rounded)")
    make.add_argument("--height", type=int, default=None, help="grid height (default: agents / width)")
    make.add_argument("--radius", type=float, default=None, help="random-geometric connection radius, metres")
    make.add_argument("--seed", type=int, default=0)
    make.add_argument("--dimension", type=int, choices=[2, 3], default=3)
    make.add_argument("--spread", type=float, default=None, metavar="DEG",
                      help="orientations within DEG of a common frame (default: uniform on SO(3))")
    _add_noise_options(make)
    make.add_argument("--out", required=True, help="scenario file to write")
    make.set_defaults(func=_make)

    conv = scen.add_parser("from-g2o", help="a scenario from a g2o file (one agent per vertex, or --agents K blocks)")
    conv.add_argument("file")
    conv.add_argument("--agents", type=int, default=None, metavar="K")
    conv.add_argument("--out", required=True)
    conv.set_defaults(func=_from_g2o)

    for name in EXTRA_MODULES:
        importlib.import_module(name).register(scen)


def _make(args: argparse.Namespace) -> int:
    common = dict(seed=args.seed, noise_t=args.noise_t, noise_r_deg=args.noise_r,
                  dimension=args.dimension, spread_deg=args.spread)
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
    scenario = generators.from_g2o(args.file, args.agents)
    save_scenario(scenario, args.out)
    agents = scenario.n if scenario.owner is None else args.agents
    print(f"wrote {args.out}: {scenario.name}, {scenario.n} poses, {agents} agents, "
          f"{scenario.measurements.m} measurements")
    return 0
