"""``swarmpose plot``: a run report, a g2o file or a benchmark document as a PNG figure
(:mod:`swarmpose.tools.plots.team`, :mod:`swarmpose.tools.plots.bench`; docs/results.md)."""

from __future__ import annotations

import argparse
import dataclasses
from typing import TYPE_CHECKING

from swarmpose.errors import InputError, SwarmposeError
from swarmpose.runtime.arguments import output_file_ending
from swarmpose.tools.evaluation.truth import truth_for_poses
from swarmpose.tools.plots.inputs import PLANES, Picture, Poses, g2o_picture, graph_edges, read_json, report_picture

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plot", help="draw a run report, a g2o file or a benchmark document as a PNG figure",
        description="A run report (spawn/observe/simulate JSON): the team's poses from above and its convergence "
        "curve with joins and leaves; a g2o file: its poses and edges; a benchmark document (bench runtime, faults, "
        "distributed): its figure. See docs/results.md.")
    p.add_argument("file", metavar="REPORT.json|SOLUTION.g2o|BENCH.json", help="what to draw")
    p.add_argument("--truth", metavar="FILE", help="ground truth to draw the estimate against: a scenario JSON with "
                   "truth (its edges are drawn too) or a TUM / KITTI trajectory (matched by pose id when its stamps "
                   "are the ids, else by order)")
    p.add_argument("--graph", metavar="FILE.g2o|SCENARIO.json", help="the measured pairs to draw as edges")
    p.add_argument("--plane", choices=tuple(PLANES), default="xy", help="the plane a 3-D team is seen in "
                   "(default xy: from above)")
    p.add_argument("--out", required=True, metavar="FILE.png", type=output_file_ending(".png"),
                   help="the PNG to write (its folder is checked before drawing)")
    p.set_defaults(func=run)


def _picture(path: str) -> Picture | Figure:
    """The picture of a run report or g2o file, or a benchmark document's finished figure."""
    if path.lower().endswith(".g2o"):
        return g2o_picture(path)
    doc = read_json(path, "input")
    if not isinstance(doc, dict):
        raise InputError(path, None, "expected a JSON object: a run report or a benchmark document")
    if "benchmark" in doc:
        from swarmpose.tools.plots.bench import bench_figure

        return bench_figure(path, doc)
    if str(doc.get("format", "")).startswith("swarmpose-scenario"):
        raise InputError(path, None, "a scenario, not a run report: give it as --truth or --graph")
    if "estimates" not in doc and "poses" not in doc:
        raise InputError(path, None, 'neither a run report ("estimates" or "poses") nor a benchmark document '
                                     '("benchmark")')
    return report_picture(path, doc)


def figure(args: argparse.Namespace) -> Figure:
    """The figure ``args`` ask for."""
    drawn = _picture(args.file)
    from swarmpose.tools.plots.team import team_figure  # matplotlib, only for this command

    if not isinstance(drawn, Picture):
        if args.truth or args.graph:
            raise SwarmposeError("--truth and --graph apply to run reports and g2o files, not to benchmark documents")
        return drawn
    truth = None
    if args.truth:
        poses = drawn.poses
        found = truth_for_poses(args.truth, poses.ids, poses.dimension)
        truth = Poses(ids=poses.ids, t=found.t, R=found.R)
        if found.edges is not None and drawn.edges is None:
            drawn = dataclasses.replace(drawn, edges=found.edges)
    if args.graph:
        drawn = dataclasses.replace(drawn, edges=graph_edges(args.graph))
    return team_figure(drawn, truth, args.plane)


def run(args: argparse.Namespace) -> int:
    from swarmpose.tools.plots.team import save_png

    save_png(figure(args), args.out)
    print(f"wrote {args.out}")
    return 0
