"""Pictures of a team: (a) its poses and measurement graph seen along one axis, against ground truth
when given, and (b) its convergence curve with the agents' joins and leaves.

Drawn with matplotlib's object API on an Agg canvas (no pyplot, no global state), so the same
input gives the same PNG bytes.  Against truth the estimate is first moved by the rigid transform
that best aligns it (:func:`swarmpose.tools.evaluation.truth.rigid_alignment`): a team's estimate
lives in a frame of its own.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from swarmpose.errors import SwarmposeError
from swarmpose.files import write_atomically
from swarmpose.tools.evaluation.truth import rigid_alignment
from swarmpose.tools.plots.inputs import PLANES, Curve, Picture, Poses

DPI = 120
# Above this many poses no heading arrows (they would hide the graph); up to LABELS_MAX, ids are written.
ARROWS_MAX = 300
LABELS_MAX = 30
# Owners get a colour each (tab20) up to this many; one colour beyond.
OWNER_COLOURS_MAX = 20
EVENT_LABELS_MAX = 12
# Curves of fewer points than this are drawn dotted between them (the report samples the evaluations).
DENSE_CURVE = 20


def new_figure(width: float, height: float) -> Figure:
    """A figure on its own Agg canvas (constrained layout)."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: Figure, path: str | Path) -> None:
    """Write ``fig`` as PNG at :data:`DPI`; an unwritable path is a one-line error."""
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=DPI, format="png")
    try:
        write_atomically(path, buffer.getvalue())
    except OSError as exc:
        raise SwarmposeError(f"cannot write {path}: {exc.strerror}") from None


def _index(ids: np.ndarray, wanted: np.ndarray, what: str) -> np.ndarray:
    """Row of each ``wanted`` id in ``ids`` (sorted); ids not there are an error naming ``what``."""
    rows = np.clip(np.searchsorted(ids, wanted), 0, len(ids) - 1)
    missing = np.unique(wanted[ids[rows] != wanted])
    if missing.size:
        shown = ", ".join(str(int(a)) for a in missing[:5]) + (", …" if missing.size > 5 else "")
        raise SwarmposeError(f"{what} has pose ids the estimate lacks: {shown}")
    return rows


def align_to_truth(poses: Poses, truth: Poses) -> tuple[Poses, np.ndarray, np.ndarray]:
    """(the estimate moved onto the truth, the truth positions of its poses (NaN where the truth has
    none), the translation errors of the shared poses)."""
    d = poses.dimension
    common, mine, theirs = np.intersect1d(poses.ids, truth.ids, return_indices=True)
    if not common.size:
        raise SwarmposeError("the truth shares no pose id with the estimate")
    truth_t, truth_R = truth.t[theirs, :d], truth.R[theirs, :d, :d]
    Rg, tg = rigid_alignment(truth_t, truth_R, poses.t[mine], poses.R[mine])
    moved = Poses(ids=poses.ids, t=poses.t @ Rg.T + tg, R=Rg @ poses.R, owner=poses.owner)
    target = np.full_like(poses.t, np.nan)
    target[mine] = truth_t
    return moved, target, np.linalg.norm(moved.t[mine] - truth_t, axis=1)


def _colours(poses: Poses) -> tuple[list[str] | str, list[tuple[str, int]]]:
    """A colour per pose (by owner when agents own several poses) and the legend's (colour, agent) pairs."""
    owner = poses.owner
    if owner is None or np.array_equal(owner, poses.ids):
        return "C0", []
    agents = np.unique(owner)
    if len(agents) > OWNER_COLOURS_MAX:
        return "C0", []
    from matplotlib import colormaps

    palette = colormaps["tab10" if len(agents) <= 10 else "tab20"]
    colour = {int(a): palette(k) for k, a in enumerate(agents)}
    from matplotlib.colors import to_hex

    return [to_hex(colour[int(a)]) for a in owner], [(to_hex(colour[int(a)]), int(a)) for a in agents]


def _draw_poses(ax: Axes, poses: Poses, plane: tuple[int, int], label: str) -> list[tuple[str, int]]:
    """Positions, headings (the body x-axis, projected) and, for small teams, ids."""
    a, b = plane
    x, y = poses.t[:, a], poses.t[:, b]
    colours, owners = _colours(poses)
    n = len(poses.ids)
    ax.scatter(x, y, s=36 if n <= ARROWS_MAX else 6, c=colours, zorder=3, label=label, edgecolors="none")
    if n <= ARROWS_MAX:
        extent = max(float(np.ptp(x)), float(np.ptp(y)), 1e-9)
        length = 0.07 * extent
        ax.quiver(x, y, poses.R[:, a, 0] * length, poses.R[:, b, 0] * length, angles="xy", scale_units="xy", scale=1,
                  color=colours, width=0.004, zorder=3)
    if n <= LABELS_MAX:
        for k, pid in enumerate(poses.ids):
            ax.annotate(str(pid), (x[k], y[k]), xytext=(5, 5), textcoords="offset points", fontsize=8, color="0.25")
    return owners


def draw_map(ax: Axes, picture: Picture, truth: Poses | None, plane: str, prefix: str = "") -> None:
    """Panel ``prefix`` (e.g. "(a) "): the graph's edges, the poses and, when given, the truth they are
    aligned to."""
    poses = picture.poses
    if poses.dimension == 2 and plane != "xy":
        raise SwarmposeError(f"--plane {plane} needs a 3-D team; this one is 2-D")
    a, b = PLANES[plane]
    handles: list[Line2D] = []
    note = ""
    if truth is not None:
        poses, target, errors = align_to_truth(poses, truth)
        ax.scatter(target[:, a], target[:, b], s=40, facecolors="none", edgecolors="k", lw=0.8, zorder=2)
        ax.add_collection(LineCollection(list(np.stack([poses.t[:, [a, b]], target[:, [a, b]]], axis=1)),
                                         colors="tab:red", lw=0.8, zorder=2))
        handles += [Line2D([], [], ls="", marker="o", mfc="none", mec="k", label="truth"),
                    Line2D([], [], color="tab:red", lw=0.8, label="error")]
        note = (f"estimate rigidly aligned to truth; position error RMS {np.sqrt(np.mean(errors**2)):.3g} m, "
                f"max {errors.max():.3g} m")
    if picture.edges is not None and len(picture.edges):
        rows = _index(poses.ids, picture.edges.ravel(), "the graph").reshape(-1, 2)
        ax.add_collection(LineCollection(list(poses.t[rows][:, :, [a, b]]), colors="0.6", lw=0.8, zorder=1))
        handles.append(Line2D([], [], color="0.6", lw=0.8, label=f"measured pairs ({len(rows)})"))
    owners = _draw_poses(ax, poses, (a, b), picture.what)
    handles.insert(0, Line2D([], [], ls="", marker="o", color="C0" if not owners else "0.3",
                             label=picture.what + (" (aligned)" if truth is not None else "")))
    handles += [Line2D([], [], ls="", marker="o", color=c, label=f"agent {agent}") for c, agent in owners[:10]]
    ax.legend(handles=handles, fontsize=8, loc="best")
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.08)
    ax.autoscale_view()
    names = "xyz"
    ax.set_xlabel(f"{names[a]}  [m]")
    ax.set_ylabel(f"{names[b]}  [m]")
    view = "from above" if plane == "xy" else f"in the {names[a]}–{names[b]} plane"
    ax.set_title(f"{prefix}the poses {view}" + (f"\n{note}" if note else ""), fontsize=10)
    ax.grid(alpha=0.3)


def _draw_events(ax: Axes, events: tuple[tuple[float, str, int], ...]) -> list[Line2D]:
    styles = {"join": ("tab:green", ":"), "leave": ("tab:red", "--")}
    handles = []
    for kind, (colour, ls) in styles.items():
        times = [(t, agent) for t, e, agent in events if e == kind and math.isfinite(t)]
        for k, (t, agent) in enumerate(times):
            ax.axvline(t, color=colour, ls=ls, lw=1.0, alpha=0.8, zorder=1)
            if len(events) <= EVENT_LABELS_MAX:  # staggered, so close events stay readable
                ax.annotate(f"{agent}", (t, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -10 - 9 * (k % 3)),
                            textcoords="offset points", fontsize=7, color=colour)
        if times:
            handles.append(Line2D([], [], color=colour, ls=ls, label=f"agent {kind}s ({len(times)})"))
    return handles


def _floor(curve: Curve) -> float:
    """Where the values that are not positive (NaN on the log scale) are drawn: below everything else."""
    values = [*curve.y[np.isfinite(curve.y)], *([curve.tol] if curve.tol is not None else []),
              *([curve.final[1]] if curve.final is not None and math.isfinite(curve.final[1]) else [])]
    return (min(values) if values else 0.0) - 1.0


def draw_curve(ax: Axes, curve: Curve) -> None:
    """Panel (b): the convergence curve ending at the verdict, the tolerance, joins and leaves.

    Values that are not positive (a distance of 0, a cost at or below the centralized optimum to
    round-off: NaN on the log scale) are drawn as ▼ on a floor below the curve."""
    handles = _draw_events(ax, curve.events)
    x, y = curve.x, curve.y
    if curve.final is not None:
        x, y = np.append(x, curve.final[0]), np.append(y, curve.final[1])
    floor = _floor(curve)
    nonpositive = ~np.isfinite(y)
    shown = np.where(nonpositive, floor, y)
    style = "-" if len(x) >= DENSE_CURVE else ":"  # a few samples joined by straight lines: dotted
    ax.plot(x, shown, style, color="C0", lw=1.4, zorder=3)
    ax.plot(x[~nonpositive], shown[~nonpositive], "o", color="C0", ms=3, zorder=3)
    handles.insert(0, Line2D([], [], color="C0", ls=style, marker="o", ms=3, label=f"evaluations ({len(x)})"))
    if nonpositive.any():
        ax.plot(x[nonpositive], shown[nonpositive], "v", color="C0", ms=6, zorder=3)
        handles.append(Line2D([], [], ls="", marker="v", color="C0", label="not positive (≤ 0), drawn at the floor"))
    if curve.final is not None:
        ax.plot(x[-1], shown[-1], "*", color="tab:red", ms=13, zorder=4)
        handles.append(Line2D([], [], ls="", marker="*", color="tab:red", ms=10, label="verdict"))
    if curve.tol is not None:
        ax.axhline(curve.tol, color="0.3", ls="--", lw=1.0)
        handles.append(Line2D([], [], color="0.3", ls="--", label=f"tolerance 1e{curve.tol:.3g}"))
    ax.legend(handles=handles, fontsize=8, loc="best")
    ax.set_xlabel(curve.xlabel)
    ax.set_ylabel(curve.ylabel)
    ax.set_title("(b) convergence", fontsize=10)
    ax.grid(alpha=0.3)


def team_figure(picture: Picture, truth: Poses | None = None, plane: str = "xy") -> Figure:
    """The figure of ``picture``: panel (a) alone, or (a) and (b) when it has a curve."""
    if plane not in PLANES:
        raise SwarmposeError(f"unknown plane {plane!r}; choose from {', '.join(PLANES)}")
    if picture.curve is None:
        fig = new_figure(7.0, 6.5)
        draw_map(fig.subplots(), picture, truth, plane)
    else:
        fig = new_figure(14.0, 6.0)
        left, right = fig.subplots(1, 2, width_ratios=[1.0, 1.15])
        draw_map(left, picture, truth, plane, "(a) ")
        draw_curve(right, picture.curve)
    fig.suptitle(picture.title, fontsize=11)
    return fig
