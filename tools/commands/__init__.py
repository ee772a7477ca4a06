"""The ``swarmpose`` subcommands: argparse and printing over the library, one module per command group."""
