"""``swarmpose bench …``: benchmarks that write JSON; each kind lives in its own module."""

from __future__ import annotations

import argparse
import importlib

# Modules that each add one ``bench`` subcommand via ``register(bench_subparsers)``.
BENCH_MODULES: tuple[str, ...] = ("swarmpose.tools.bench.runtime", "swarmpose.tools.bench.faults", "swarmpose.tools.bench.distributed", "swarmpose.tools.bench.simulate", "swarmpose.tools.bench.solve", "swarmpose.tools.bench.tls")


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("bench", help="run a benchmark and write its figures as JSON")
    bench_sub = parser.add_subparsers(dest="bench", metavar="BENCHMARK", required=True)
    for name in BENCH_MODULES:
        importlib.import_module(name).register(bench_sub)
