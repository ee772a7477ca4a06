"""The footprint of a team's processes over a soak: does any of them grow?

Each sampled process (:class:`~swarmpose.tools.bench.sampling.Incarnation`) is fitted from the end
of the soak's warm-up, or ``warmup_s`` after its own first sample if it started later (a restarted
agent or router settles first), and only when at least :data:`MIN_FIT_SAMPLES` samples remain; each
of its quantities is fitted by the rule of :mod:`swarmpose.tools.bench.growth`.  A process kind
(router, agent, observer) shows *no growth beyond noise* when no fitted process of it grows in a
:data:`JUDGED` quantity: its anonymous memory (what a leak would add to), descriptors and threads.
The whole resident set is fitted and reported too, but not judged: its file-backed part is the code
of the shared libraries, paged in as it first runs — a Zenoh client's first reconnection to a
restarted router reads about 1 MiB of the library's code, once (docs/runtime.md, "Reliability: soak
under chaos").
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swarmpose.tools.bench.growth import FLOORS, assess
from swarmpose.tools.bench.sampling import QUANTITIES, Incarnation

MIN_FIT_SAMPLES = 10
NO_GROWTH = "no growth beyond noise"
GROWTH = "growth beyond noise"
NOT_FITTED = "not fitted: no process of this kind lived long enough"
KINDS = ("router", "agent", "observer")
JUDGED = ("anon_kib", "fds", "threads")


def fit_window(inc: Incarnation, faults_start_s: float, warmup_s: float) -> np.ndarray:
    """The samples of ``inc`` that its fit uses (a boolean mask)."""
    return np.asarray(inc.t >= max(faults_start_s, float(inc.t[0]) + warmup_s))


def incarnation_report(inc: Incarnation, faults_start_s: float | None, warmup_s: float) -> dict[str, Any]:
    """One process: its life on the observer's clock, its samples, and per quantity first/last/max and
    its fit."""
    mask = fit_window(inc, faults_start_s, warmup_s) if faults_start_s is not None else np.zeros(len(inc.t), bool)
    fitted = int(mask.sum()) >= MIN_FIT_SAMPLES
    out: dict[str, Any] = {"name": inc.name, "kind": inc.kind, "pid": inc.pid, "first_s": float(inc.t[0]),
                           "last_s": float(inc.t[-1]), "samples": len(inc.t), "fitted": fitted,
                           "series": {"t": np.round(inc.t, 2).tolist(),
                                      **{q: inc.values[q].astype(int).tolist() for q in QUANTITIES}}}
    for q in QUANTITIES:
        y = inc.values[q]
        row: dict[str, Any] = {"first": float(y[0]), "last": float(y[-1]), "max": float(y.max())}
        if fitted:
            row["fit_first"], row["fit_last"] = float(y[mask][0]), float(y[mask][-1])
            row["fit"] = assess(inc.t[mask], y[mask], FLOORS[q]).to_dict()
        out[q] = row
    return out


def _quantity_summary(rows: list[dict[str, Any]], q: str) -> dict[str, Any]:
    fitted = [r for r in rows if r["fitted"]]
    base = fitted or rows
    slopes = [r[q]["fit"]["slope_per_min"] for r in fitted]
    first_key, last_key = ("fit_first", "fit_last") if fitted else ("first", "last")
    return {
        "first": float(np.median([r[q][first_key] for r in base])),
        "last": float(np.median([r[q][last_key] for r in base])),
        "max": max(r[q]["max"] for r in rows),
        "slope_per_min": {"median": float(np.median(slopes)) if slopes else None,
                          "max": max(slopes) if slopes else None},
        "growth_max": max((r[q]["fit"]["growth"] for r in fitted), default=None),
        "grows": [f"{r['name']} (pid {r['pid']})" for r in fitted if r[q]["fit"]["grows"]],
        "judged": q in JUDGED,
    }


def kind_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """One process kind: how many processes, how many fitted, per quantity the medians of the fitted
    processes' first and last fitted samples (of all samples if none was fitted), the maximum, the
    slopes (median, max), the largest growth, who grows and whether it is judged; the verdict."""
    fitted = [r for r in rows if r["fitted"]]
    out: dict[str, Any] = {"processes": len(rows), "fitted": len(fitted)}
    for q in QUANTITIES:
        out[q] = _quantity_summary(rows, q)
    grows = any(out[q]["grows"] for q in JUDGED)
    out["verdict"] = NOT_FITTED if not fitted else GROWTH if grows else NO_GROWTH
    return out


def footprint(incarnations: list[Incarnation], faults_start_s: float | None, warmup_s: float) -> dict[str, Any]:
    """Every process's report and each kind's summary; ``no_growth`` when every kind was fitted and
    none grows."""
    rows = [incarnation_report(inc, faults_start_s, warmup_s) for inc in incarnations]
    kinds = {k: kind_summary([r for r in rows if r["kind"] == k]) for k in KINDS if any(r["kind"] == k for r in rows)}
    return {"kinds": kinds, "processes": rows,
            "no_growth": bool(kinds) and all(s["verdict"] == NO_GROWTH for s in kinds.values())}
