"""One README-ready figure per benchmark document of ``swarmpose bench runtime|faults|distributed``
(:mod:`swarmpose.tools.bench`), drawn from the document alone.

* runtime — seconds to converge against team size (from launch, from the whole team alive), and
  the agents' median iterations against the synchronous simulation's;
* faults — seconds from the team first alive to converged per case, with the ratio to fault-free;
* distributed — the relative cost gap over time of each dataset split, and the teams' edge-wise
  relative rotation error to truth by estimator (against the measurements' own).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from swarmpose.errors import InputError
from swarmpose.problem.fields import Fields
from swarmpose.tools.plots.team import new_figure


def _rows(f: Fields, doc: dict[str, Any], key: str) -> list[dict[str, Any]]:
    return [f.mapping(r, f"{key}[{k}]") for k, r in enumerate(f.listing(doc, key))]


def _number(v: Any) -> float:
    """A JSON number, NaN when null or not a number (a run that did not converge has no time)."""
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else math.nan


def _value(row: dict[str, Any], key: str) -> float:
    return _number(row.get(key))


def _runtime(f: Fields, doc: dict[str, Any]) -> Figure:
    rows = sorted(_rows(f, doc, "results"), key=lambda r: _value(r, "agents"))
    agents = np.array([_value(r, "agents") for r in rows])
    fig = new_figure(12.0, 4.8)
    left, right = fig.subplots(1, 2)
    for key, label, marker in (("launch_to_converged_s", "from launch", "o"),
                               ("all_alive_to_converged_s", "from the whole team alive", "s")):
        left.plot(agents, [_value(r, key) for r in rows], f"-{marker}", label=label)
    failed = [r for r in rows if not r.get("converged")]
    if failed:
        left.plot([_value(r, "agents") for r in failed], [_value(r, "wall_s") for r in failed], "x", color="tab:red",
                  ms=10, mew=2, label="not converged (wall time)")
    for r in rows:  # the rate differs by size under --rate auto
        left.annotate(f"{_value(r, 'rate_hz'):g} Hz", (_value(r, "agents"), _value(r, "launch_to_converged_s")),
                      xytext=(0, 6), textcoords="offset points", ha="center", fontsize=8, color="0.3")
    left.set(xlabel="agents", ylabel="seconds to converge", title="(a) time to converge (agent rate noted)")
    right.plot(agents, [_value(r, "iterations_median") for r in rows], "-o", label="agents' median iterations")
    right.plot(agents, [_value(r, "sim_sync_iterations") for r in rows], "--s", label="synchronous simulation")
    right.set(xlabel="agents", ylabel="iterations to converge", title="(b) iterations")
    for ax in (left, right):
        ax.set_xticks(agents)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"swarmpose bench runtime: random-geometric teams, tol {doc.get('tol')}, --rate {doc.get('rate_hz')}",
                 fontsize=11)
    return fig


def _faults(f: Fields, doc: dict[str, Any]) -> Figure:
    rows = _rows(f, doc, "results")
    fig = new_figure(9.0, 0.6 * len(rows) + 1.8)
    ax = fig.subplots()
    seconds = np.array([_value(r, "seconds_to_converge") for r in rows])
    y = np.arange(len(rows))[::-1]
    ax.barh(y, np.nan_to_num(seconds), color=["C0" if r.get("converged") else "tab:red" for r in rows])
    right = max(np.nanmax(seconds) if np.isfinite(seconds).any() else 1.0, 1e-9)
    for k, r in enumerate(rows):
        ratio = _value(r, "ratio_to_fault_free")
        text = "not converged" if not math.isfinite(seconds[k]) else (
            f"{seconds[k]:.2f} s" + (f"  (×{ratio:.2f})" if math.isfinite(ratio) else "")
            + f", {_value(r, 'iterations_median'):g} iterations")
        ax.annotate(text, (np.nan_to_num(seconds[k]), y[k]), xytext=(4, 0), textcoords="offset points",
                    va="center", fontsize=8, color="k" if math.isfinite(seconds[k]) else "tab:red")
    ax.set_yticks(y, [str(r.get("case")) for r in rows])
    ax.set_xlim(0, right * 1.55)
    ax.set_xlabel("seconds from the team first alive to converged  (× ratio to fault-free)")
    ax.grid(alpha=0.3, axis="x")
    ax.set_title(f"swarmpose bench faults: {doc.get('agents')} agents, {doc.get('rate_hz')} Hz, tol {doc.get('tol')}",
                 fontsize=11)
    return fig


def _gap_panel(ax: Axes, rows: list[dict[str, Any]], tol: float) -> None:
    """Each dataset split's relative cost gap over time, ending at its verdict (★)."""
    for k, r in enumerate(rows):
        points = [p for p in (r.get("gap_over_time") or []) if isinstance(p, list) and len(p) == 2]
        t, gap = [_number(p[0]) for p in points], [_number(p[1]) for p in points]
        final_s, final_gap = _value(r, "seconds_after_all_alive"), _value(r, "relative_gap")
        if math.isfinite(final_s) and final_gap > 0:
            t, gap = [*t, final_s], [*gap, math.log10(final_gap)]
        label = f"{r.get('dataset')}, {r.get('agents')} agents" + ("" if r.get("converged") else " (not converged)")
        ax.plot(t, gap, ":o", color=f"C{k % 10}", ms=3, label=label)
        if math.isfinite(final_s) and final_gap > 0:
            ax.plot(t[-1], gap[-1], "*", color=f"C{k % 10}", ms=12)
    if tol > 0:
        ax.axhline(math.log10(tol), color="0.3", ls="--", lw=1.0, label=f"tolerance {tol:g}")
    ax.set(xlabel="seconds after the whole team is alive", ylabel="log10 relative cost gap (f − f*)/f*",
           title="(a) dataset splits, gauss-newton: the gap over time (★ verdict)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)


def _truth_panel(ax: Axes, rows: list[dict[str, Any]]) -> None:
    """Each team's edge-wise relative rotation RMS to truth per estimator (log scale: they differ by
    orders of magnitude), and the measurements' own."""
    teams = list(dict.fromkeys(str(r.get("team")) for r in rows))
    estimators = list(dict.fromkeys(str(r.get("estimator")) for r in rows))
    markers = "osD^v"
    for k, team in enumerate(teams):
        for e, estimator in enumerate(estimators):
            row = next((r for r in rows if r.get("team") == team and r.get("estimator") == estimator), {})
            errors = row.get("error_to_truth") or {}
            rms = _value(errors.get("relative_rotation_deg") or {}, "rms")
            x = k + (e - (len(estimators) - 1) / 2) * 0.25
            ax.plot(x, rms, markers[e % len(markers)], color=f"C{e}", ms=9, label=estimator if k == 0 else "_nolegend_")
            if math.isfinite(rms):
                ax.annotate(f"{rms:.3g}°", (x, rms), xytext=(8, -3), textcoords="offset points", fontsize=8)
            own = _value(errors.get("measurement_relative_rotation_deg") or {}, "rms")
            if math.isfinite(own) and e == 0:
                ax.hlines(own, k - 0.4, k + 0.4, colors="k", linestyles="--", lw=1.0,
                          label="the measurements' own" if k == 0 else "_nolegend_")
                ax.annotate(f"{own:.3g}°", (k - 0.4, own), xytext=(0, 3), textcoords="offset points", fontsize=8)
    ax.set_xticks(range(len(teams)), teams)
    ax.set_xlim(-0.6, len(teams) - 0.4)
    ax.set_yscale("log")
    ax.set(ylabel="edge-wise relative rotation error to truth, RMS  [deg]",
           title="(b) one-pose-per-agent teams: error to truth")
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3, axis="y", which="both")


def _distributed(f: Fields, doc: dict[str, Any]) -> Figure:
    datasets, teams = _rows(f, doc, "datasets"), _rows(f, doc, "teams")
    if not datasets and not teams:
        raise f.fail("datasets", "and teams are both empty: nothing to draw")
    panels = [p for p, rows in (("datasets", datasets), ("teams", teams)) if rows]
    fig = new_figure(6.5 * len(panels) + 0.5, 5.2)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, panel in zip(axes, panels, strict=True):
        if panel == "datasets":
            _gap_panel(ax, datasets, _value(doc, "tol"))
        else:
            _truth_panel(ax, teams)
    fig.suptitle(f"swarmpose bench distributed: tol {doc.get('tol')}, budget {doc.get('timeout_s')} s a run",
                 fontsize=11)
    return fig


FIGURES: dict[str, Callable[[Fields, dict[str, Any]], Figure]] = {
    "runtime": _runtime, "faults": _faults, "distributed": _distributed,
}


def bench_figure(path: str, doc: dict[str, Any]) -> Figure:
    """The figure of a benchmark document (its ``benchmark`` key says which)."""
    kind = doc.get("benchmark")
    if kind not in FIGURES:
        raise InputError(path, None, f"benchmark {kind!r} has no figure (supported: {', '.join(FIGURES)})")
    return FIGURES[str(kind)](Fields(path), doc)
