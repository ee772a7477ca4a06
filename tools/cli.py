"""The ``swarmpose`` command line: one entry point, one module per subcommand group.

Each command module exposes ``register(subparsers)``, which adds its parser(s) and sets
``func`` to a callable taking the parsed namespace and returning the exit code.
Errors derived from :class:`SwarmposeError` are printed as one line, exit code 1; a bad flag or
value is argparse's usage error, one line too, exit code 2 (:mod:`swarmpose.tools.verdicts`), and so is a
:class:`~swarmpose.errors.UsageError` (flags that parse but do not go together).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from swarmpose import __version__
from swarmpose.errors import SwarmposeError, UsageError
from swarmpose.runtime.arguments import Parser
from swarmpose.tools.verdicts import EXIT_CODES_EPILOG, EXIT_USAGE

# Each command and the module that registers it, in the order shown by --help.
COMMANDS = {
    "scenario": "swarmpose.tools.commands.scenario",
    "info": "swarmpose.tools.commands.info",
    "router": "swarmpose.router.main",
    "agent": "swarmpose.runtime.main",
    "observe": "swarmpose.tools.commands.observe",
    "spawn": "swarmpose.tools.commands.spawn",
    "demo": "swarmpose.tools.commands.spawn",
    "simulate": "swarmpose.tools.commands.simulate",
    "figures": "swarmpose.tools.commands.figures",
    "plot": "swarmpose.tools.commands.plot",
    "bench": "swarmpose.tools.commands.bench",
    "deploy": "swarmpose.tools.commands.deploy",
    "solve": "swarmpose.tools.commands.solve",
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The top-level parser: with ``command`` (a name of :data:`COMMANDS`) only that command's module
    is imported and registered — what ``main`` does, so that ``swarmpose observe`` does not pay for
    the solvers' and plotting imports (a third of the full CLI's start-up CPU; on a saturated host,
    tens of seconds); otherwise every command (``--help``, a mistyped command)."""
    import importlib

    parser = Parser(
        prog="swarmpose",
        description="Distributed consensus pose estimation over Zenoh, and centralized reference solvers.",
        epilog=EXIT_CODES_EPILOG,
    )
    parser.add_argument("--version", action="version", version=f"swarmpose {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    modules = [COMMANDS[command]] if command in COMMANDS else COMMANDS.values()
    for name in dict.fromkeys(modules):
        importlib.import_module(name).register(sub)
    return parser


def _command(argv: Sequence[str]) -> str | None:
    """The command named in ``argv``: its first argument that is not an option (the top-level
    options, ``--help`` and ``--version``, take no value)."""
    return next((a for a in argv if not a.startswith("-")), None)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command(argv))
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except UsageError as exc:
        print(f"swarmpose {args.command}: error: {exc} (see swarmpose {args.command} --help)", file=sys.stderr)
        return EXIT_USAGE
    except SwarmposeError as exc:
        print(f"swarmpose {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
