"""The ``swarmpose`` command line: one entry point, one module per subcommand group.

Each command module exposes ``register(subparsers)``, which adds its parser(s) and sets
``func`` to a callable taking the parsed namespace and returning the exit code.
Errors derived from :class:`SwarmposeError` are printed as one line, exit code 1; a bad flag or
value is argparse's usage error, one line too, exit code 2 (:mod:`swarmpose.tools.verdicts`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from swarmpose import __version__
from swarmpose.errors import SwarmposeError
from swarmpose.runtime.arguments import Parser
from swarmpose.tools.verdicts import EXIT_CODES_EPILOG

# Modules that each contribute subcommands, in the order shown by --help.
COMMAND_MODULES = (
    "swarmpose.tools.commands.scenario",
    "swarmpose.tools.commands.info",
    "swarmpose.router.main",
    "swarmpose.runtime.main",
    "swarmpose.tools.commands.observe",
    "swarmpose.tools.commands.spawn",
    "swarmpose.tools.commands.simulate",
    "swarmpose.tools.commands.figures",
    "swarmpose.tools.commands.plot",
    "swarmpose.tools.commands.bench",
    "swarmpose.tools.commands.deploy",
    "swarmpose.tools.commands.solve",
)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every registered subcommand."""
    import importlib

    parser = Parser(
        prog="swarmpose",
        description="Distributed consensus pose estimation over Zenoh, and centralized reference solvers.",
        epilog=EXIT_CODES_EPILOG,
    )
    parser.add_argument("--version", action="version", version=f"swarmpose {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except SwarmposeError as exc:
        print(f"swarmpose {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
