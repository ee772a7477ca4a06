"""A run's team estimate, out in the formats users already use (README, "Results out"; docs/results.md).

Every team-running command (``spawn``, ``observe``, ``simulate``, ``demo``) takes the same three
flags (:func:`add_team_file_options`):

* ``--out TEAM.g2o`` — the team's poses as VERTEX lines and its measurements as EDGE lines (with
  the information that reads back as their SE-Sync weights), a pose graph that ``swarmpose solve``,
  GTSAM's ``readG2o`` and g2o read;
* ``--tum TEAM.txt`` — the poses as a TUM trajectory for evo, stamped with the pose ids (or with
  the stamps of a ``--truth`` TUM file matched by order, so that ``evo_ape`` associates the two);
* ``--bag TEAM.mcap`` — a ROS 2 bag (:mod:`swarmpose.tools.formats.bag`): for a run of real
  processes one message set per observer evaluation, stamped with the wall clock; for a simulation
  the convergence curve (stamped one second per iteration or round: a simulation has no clock) and
  the final poses at its end.

The poses are the report's ``poses`` and the graph the one the run was judged on
(:attr:`~swarmpose.tools.verdicts.TeamResult.graph`), so the files and the report always agree.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.problem.graph import PoseGraph
from swarmpose.runtime.arguments import output_file, output_file_ending
from swarmpose.tools.evaluation.truth import Truth, absolute_pose_error, truth_for_poses, unless_diverged
from swarmpose.tools.formats.bag import BagRecorder, TeamBag
from swarmpose.tools.formats.g2o import write_g2o
from swarmpose.tools.formats.poses import read_pose_entries
from swarmpose.tools.formats.trajectory import write_tum
from swarmpose.tools.verdicts import TeamResult

if TYPE_CHECKING:
    from swarmpose.tools.observe.observer import Observer

# The observer re-evaluates every 0.1 s; a bag of a large team records at most one set a second.
LARGE_TEAM_POSES = 200
LARGE_TEAM_BAG_PERIOD_S = 1.0


@dataclass(frozen=True)
class TeamFiles:
    """Where a run writes the team's estimate (None: not written)."""

    g2o: str | None = None
    tum: str | None = None
    bag: str | None = None

    @classmethod
    def from_namespace(cls, args: argparse.Namespace) -> TeamFiles:
        return cls(g2o=getattr(args, "out", None), tum=getattr(args, "tum", None), bag=getattr(args, "bag", None))


def add_team_file_options(p: argparse.ArgumentParser) -> None:
    """``--out TEAM.g2o``, ``--tum TEAM.txt``, ``--bag TEAM.mcap`` (each checked before the run starts)."""
    p.add_argument("--out", default=None, metavar="TEAM.g2o", type=output_file_ending(".g2o"),
                   help="write the team's estimate as a g2o pose graph (poses as VERTEX, measurements as EDGE)")
    p.add_argument("--tum", default=None, metavar="TEAM.txt", type=output_file,
                   help="write the team's estimate as a TUM trajectory (evo), stamped with the pose ids")
    p.add_argument("--bag", default=None, metavar="TEAM.mcap", type=output_file_ending(".mcap"),
                   help="record the team as a ROS 2 bag (MCAP: PoseArray, /tf, the convergence distance)")


def add_truth_option(p: argparse.ArgumentParser) -> None:
    """``--truth FILE``: the report gains ``ape``, the error to that truth as ``evo_ape --align`` gives it."""
    p.add_argument("--truth", default=None, metavar="FILE",
                   help="ground truth (TUM or KITTI trajectory, or a scenario JSON): the report gains 'ape', the "
                        "absolute pose error after a rigid alignment (as evo_ape --align); TUM poses are matched "
                        "by id when the stamps are the pose ids, else by order")


@dataclass(frozen=True)
class TeamEstimate:
    """A team's estimate on its measurement graph: pose ``k`` of ``graph`` is pose id ``ids[k]``."""

    graph: PoseGraph
    ids: np.ndarray
    t: np.ndarray
    R: np.ndarray


def team_estimate(result: TeamResult) -> TeamEstimate | None:
    """The estimate of ``result`` on its graph, or None when the run has no complete one (no
    graph, a diverged team, poses missing for some of the graph's vertices)."""
    graph, entries = result.graph, result.report.get("poses")
    if graph is None or not entries:
        return None
    ids, _, t, R = read_pose_entries(entries)
    vertex_ids = np.arange(graph.n) if graph.ids is None else np.asarray(graph.ids)
    at = np.clip(np.searchsorted(ids, vertex_ids), 0, len(ids) - 1)
    if len(ids) != graph.n or not np.array_equal(ids[at], vertex_ids):
        return None
    return TeamEstimate(graph=graph, ids=vertex_ids, t=t[at], R=R[at])


def read_truth(path: str | None, estimate: TeamEstimate | None) -> Truth | None:
    """The truth of ``estimate``'s poses from ``--truth``, if both exist."""
    if path is None or estimate is None:
        return None
    return truth_for_poses(path, estimate.ids, estimate.graph.dimension)


def add_truth_errors(report: dict[str, Any], truth_path: str, estimate: TeamEstimate | None,
                     truth: Truth | None) -> None:
    """``report["ape"]``: the absolute pose error to ``truth`` (None when there is no estimate to compare)."""
    ape = None
    if estimate is not None and truth is not None:
        ape = unless_diverged(lambda: absolute_pose_error((truth.t, truth.R), (estimate.t, estimate.R)))
    report["ape"] = None if ape is None else {"truth": truth_path, **ape}


def write_team_files(files: TeamFiles, estimate: TeamEstimate | None, truth: Truth | None = None) -> list[str]:
    """Write the g2o and TUM files of ``estimate`` (the bag is recorded during the run); the paths
    written.  Without an estimate (diverged, or no team), asking for them is an error."""
    if not (files.g2o or files.tum):
        return []
    if estimate is None:
        raise SwarmposeError("no complete team estimate to write (no team seen, or it diverged): "
                             f"{', '.join(p for p in (files.g2o, files.tum) if p)} not written")
    written = []
    if files.g2o:
        write_g2o(files.g2o, estimate.graph, estimate.t, estimate.R)
        written.append(files.g2o)
    if files.tum:
        stamps = truth.stamps if truth is not None else estimate.ids
        write_tum(files.tum, stamps, estimate.t, estimate.R)
        written.append(files.tum)
    return written


@contextlib.contextmanager
def recording(files: TeamFiles) -> Iterator[list[Callable[[Observer], None]]]:
    """The observer callbacks that record ``files.bag`` during a run (none without ``--bag``); the
    bag is finished when the block ends, however it ends."""
    if not files.bag:
        yield []
        return
    with BagRecorder(files.bag) as recorder:
        def tick(observer: Observer) -> None:
            judge = observer.judge
            if judge is not None and len(judge.pose_ids) > LARGE_TEAM_POSES:
                recorder.period_s = LARGE_TEAM_BAG_PERIOD_S
            recorder.tick(observer)

        yield [tick]


def _simulated_curve(report: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """A simulation report's convergence curve: iterations (or rounds, steps) and the relative
    distance (consensus) or the relative cost gap (gauss-newton) after each."""
    history = report["history"]
    if "log10_distance" in history:
        return np.asarray(history["iteration"], dtype=np.float64), 10.0 ** np.asarray(history["log10_distance"])
    steps = "rounds" if "rounds" in history else "steps"
    f_star = float(report["cost_centralized"])
    return np.asarray(history[steps], dtype=np.float64), (np.asarray(history["cost"]) - f_star) / f_star


def write_simulated_bag(path: str, report: dict[str, Any], estimate: TeamEstimate | None) -> None:
    """The bag of a simulation: ``/swarmpose/distance`` along its curve, stamped one second per
    iteration (or round), then the final poses at the last stamp."""
    x, values = _simulated_curve(report)
    with TeamBag(path) as bag:
        for k, value in zip(x[:-1], values[:-1], strict=True):
            bag.write_distance(int(k * 1e9), float(value))
        last_ns = int(x[-1] * 1e9) if len(x) else 0
        last = float(values[-1]) if len(values) else None
        if estimate is not None:
            bag.write(last_ns, estimate.ids, estimate.t, estimate.R, last)
        elif last is not None and math.isfinite(last):
            bag.write_distance(last_ns, last)


def export_team(result: TeamResult, files: TeamFiles, truth_path: str | None = None,
               simulated: bool = False) -> tuple[TeamResult, list[str]]:
    """After a run: the report with ``ape`` (when ``truth_path``), the g2o/TUM files written (and a
    simulation's bag); returns the result and the paths written."""
    estimate = team_estimate(result)
    truth = read_truth(truth_path, estimate)
    report = result.report
    if truth_path is not None:
        report = dict(report)
        add_truth_errors(report, truth_path, estimate, truth)
    written = write_team_files(files, estimate, truth)
    if simulated and files.bag:
        write_simulated_bag(files.bag, report, estimate)
    if files.bag:
        written.append(files.bag)
    return dataclasses.replace(result, report=report), written

