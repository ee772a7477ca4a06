"""The analogues of the consensus paper's Fig. 2 and Fig. 3 (§VI).

Five-agent paper ring, synchronous Euler steps of the per-agent law, per-agent norms
``‖t̂_i‖`` and ``‖x̂_i‖`` against time ``k·ε``:

* ``fig2.png`` — divergence: (a) translation-only (case 1), (b) rotation and (c) coupled
  translation of full pose estimation (case 2), with one inconsistent edge (``broken-edge``,
  solid) and with no consistency (``raw``, dotted); dashed: the Theorem 3 equilibrium
  under pairwise consistency.
* ``fig3.png`` — convergence under pairwise (hence minimal) consistency, same panels,
  dashed: the Theorem 3 equilibrium.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from swarmpose.consensus.problem import Problem, build_problem
from swarmpose.tools.scenarios.generators import paper_ring
from swarmpose.tools.simulation.consensus import Run, run_sync

if TYPE_CHECKING:  # matplotlib is imported where the figures are drawn
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

DIVERGENCE_TIME = 100.0
CONVERGENCE_TIME = 12.0
# Plot with a quarter of the default step, so the curves follow the continuous-time dynamics (1).
REFINE = 4


def _trajectory(problem: Problem, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, Run]:
    """Norms of every agent's estimates at every step; the run stops early if it leaves 𝕊_2π."""
    eps = problem.default_step_size() / REFINE
    run = run_sync(problem, eps, steps=int(round(duration / eps)), tol=1e-300, record=True)
    T = np.array(run.trajectory_t)
    X = np.array(run.trajectory_x)
    time = eps * np.arange(len(T))
    return time, np.linalg.norm(T, axis=2), np.linalg.norm(X, axis=2), run


def _panel(ax: Axes, title: str, ylabel: str, curves: list[tuple[np.ndarray, np.ndarray, str, bool]],
           target: np.ndarray, end: float) -> None:
    colours = [f"C{k}" for k in range(len(target))]
    for time, values, style, stopped in curves:
        for k in range(values.shape[1]):
            ax.plot(time, values[:, k], style, color=colours[k], lw=1.4)
        if stopped:
            ax.axvline(time[-1], color="0.4", lw=0.8)
            ax.annotate("raw run stops:\n‖x̂_i‖ reaches 2π", (time[-1], 0.5), xycoords=("data", "axes fraction"),
                        xytext=(-4, 0), textcoords="offset points", ha="right", fontsize=8, color="0.3")
    for k, value in enumerate(target):
        ax.hlines(value, 0.0, end, colors=colours[k], linestyles="--", lw=1.0, alpha=0.9)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("time  k·ε")
    ax.set_ylabel(ylabel)
    ax.set_xlim(0.0, end)
    ax.grid(alpha=0.3)


def _legends(fig: Figure, n: int, styles: list[tuple[str, str]]) -> None:
    from matplotlib.lines import Line2D

    agents = [Line2D([], [], color=f"C{k}", lw=2) for k in range(n)]
    kinds = [Line2D([], [], color="k", ls=ls, lw=1.4) for ls, _ in styles]
    fig.legend(agents + kinds, [f"agent {k + 1}" for k in range(n)] + [label for _, label in styles],
               loc="lower center", ncol=n + len(styles), frameon=False, fontsize=9)


def figures(out: Path, seed: int = 0) -> list[Path]:
    """Compute both figures and write them as PNG; returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    scenario = paper_ring(5, seed=seed)
    ref = {}
    for mode in ("translation", "pose"):
        _, _, _, run = _trajectory(build_problem(scenario, mode, "pairwise"), CONVERGENCE_TIME * 4)
        ref[mode] = (np.linalg.norm(run.final.t_eq, axis=1), np.linalg.norm(run.final.x_eq, axis=1))
    paths = []

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    curves: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray, str, bool]]] = {}
    for mode in ("translation", "pose"):
        for cons, style in (("broken-edge", "-"), ("raw", ":")):
            time, tn, xn, run = _trajectory(build_problem(scenario, mode, cons), DIVERGENCE_TIME)
            curves.setdefault(mode, []).append((time, tn, xn, style, run.diverged))
    T = DIVERGENCE_TIME
    _panel(axes[0], "(a) case 1, translation-only: ‖t̂_i‖", "‖t̂_i‖  [m]",
           [(c[0], c[1], c[3], c[4]) for c in curves["translation"]], ref["translation"][0], T)
    _panel(axes[1], "(b) case 2, pose: rotation ‖x̂_i‖", "‖x̂_i‖  [rad]",
           [(c[0], c[2], c[3], c[4]) for c in curves["pose"]], ref["pose"][1], T)
    _panel(axes[2], "(c) case 2, pose: coupled translation ‖t̂_i‖ (log scale)", "‖t̂_i‖  [m]",
           [(c[0], c[1], c[3], c[4]) for c in curves["pose"]], ref["pose"][0], T)
    axes[2].set_yscale("log")
    fig.suptitle(f"Fig. 2 analogue — divergence without minimal consistency (5-agent ring, seed {seed})")
    _legends(fig, 5, [("-", "one inconsistent edge (broken-edge)"), (":", "no consistency (raw)"),
                      ("--", "Theorem 3 equilibrium (pairwise)")])
    fig.tight_layout(rect=(0, 0.07, 1, 0.95))
    paths.append(out / "fig2.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    time_t, tn_t, _, _ = _trajectory(build_problem(scenario, "translation", "pairwise"), CONVERGENCE_TIME)
    time_p, tn_p, xn_p, _ = _trajectory(build_problem(scenario, "pose", "pairwise"), CONVERGENCE_TIME)
    T = CONVERGENCE_TIME
    _panel(axes[0], "(a) case 1, translation-only: ‖t̂_i‖", "‖t̂_i‖  [m]", [(time_t, tn_t, "-", False)],
           ref["translation"][0], T)
    _panel(axes[1], "(b) case 2, pose: rotation ‖x̂_i‖", "‖x̂_i‖  [rad]", [(time_p, xn_p, "-", False)], ref["pose"][1], T)
    _panel(axes[2], "(c) case 2, pose: coupled translation ‖t̂_i‖", "‖t̂_i‖  [m]", [(time_p, tn_p, "-", False)],
           ref["pose"][0], T)
    fig.suptitle(f"Fig. 3 analogue — convergence under pairwise consistency (5-agent ring, seed {seed})")
    _legends(fig, 5, [("-", "estimate"), ("--", "Theorem 3 equilibrium")])
    fig.tight_layout(rect=(0, 0.07, 1, 0.95))
    paths.append(out / "fig3.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths
