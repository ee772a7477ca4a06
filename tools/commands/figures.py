"""``swarmpose figures``: the analogues of the consensus paper's Fig. 2 and Fig. 3
(:mod:`swarmpose.tools.plots.paper_figures`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from swarmpose.runtime.arguments import non_negative_int, output_dir


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("figures", help="regenerate the analogues of the consensus paper's Fig. 2 and Fig. 3 (PNG)")
    p.add_argument("--out-dir", default="figures", metavar="DIR", type=output_dir,
                   help="folder for fig2.png and fig3.png (default ./figures, made if needed)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the 5-agent paper ring")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from swarmpose.tools.plots.paper_figures import figures  # matplotlib, only for this command

    for path in figures(Path(args.out_dir), args.seed):
        print(path)
    return 0
