"""Terminal dashboard of a running team (rich), rendered from an observer snapshot.

:func:`render` is a pure function of a :class:`~swarmpose.tools.observe.observer.Snapshot`, so it is tested
headless by rendering to a string; :class:`Dashboard` wraps it in ``rich.live.Live``.
Layout for 80×24: a header (namespace, alive/total, elapsed, distance and its log10
trend), one row per agent — the worst ones first when the team does not fit — with a
summary line for the rest, and a footer with the consistency diagnosis.
"""

from __future__ import annotations

import math
from types import TracebackType

from rich.console import Console, Group, JustifyMethod
from rich.live import Live
from rich.table import Table
from rich.text import Text

from swarmpose.tools.observe.observer import Snapshot

SPARK = "▁▂▃▄▅▆▇█"
ROWS_FIT_24 = 12


def sparkline(values: list[float], width: int = 24) -> str:
    """A unicode sparkline of the last ``width`` values (higher = taller)."""
    vals = [v for v in values[-width:] if math.isfinite(v)]
    if not vals:
        return ""
    lo, hi = min(vals), max(vals)
    span = hi - lo or 1.0
    return "".join(SPARK[min(len(SPARK) - 1, int((v - lo) / span * (len(SPARK) - 1) + 0.5))] for v in vals)


def _fmt(value: float | None, spec: str = ".2e") -> str:
    return "—" if value is None or not math.isfinite(value) else format(value, spec)


def render(snap: Snapshot, max_rows: int = ROWS_FIT_24) -> Group:
    """The dashboard as a rich renderable."""
    dist = _fmt(snap.distance)
    header = Text.assemble(
        ("swarmpose ", "bold"), (f"ns={snap.namespace}  ", "cyan"),
        (f"alive {snap.alive}/{snap.total}  ", "green" if snap.alive == snap.total and snap.total else "yellow"),
        f"t={snap.elapsed_s:6.1f}s  ", ("dist ", "bold"), f"{dist} ", (sparkline(snap.history), "magenta"),
    )
    table = Table(expand=False, pad_edge=False, box=None, header_style="bold")
    columns: tuple[tuple[str, JustifyMethod], ...] = (
        ("id", "right"), ("alive", "center"), ("iter", "right"), ("Hz", "right"),
        ("seen ms", "right"), ("‖t̂‖", "right"), ("‖x̂‖", "right"), ("dist", "right"),
    )
    for name, justify in columns:
        table.add_column(name, justify=justify)
    rows = sorted(snap.rows, key=lambda r: (r.alive, -(r.distance if r.distance is not None else math.inf)))
    shown = rows[:max_rows] if len(rows) > max_rows else sorted(rows, key=lambda r: r.id)
    for r in shown:
        table.add_row(
            str(r.id), "[green]●[/]" if r.alive else "[red]✕[/]", str(r.iteration if r.iteration is not None else "—"),
            _fmt(r.rate_hz, ".0f"), _fmt(r.last_seen_ms, ".0f"), _fmt(r.t_norm, ".3f"), _fmt(r.x_norm, ".3f"),
            _fmt(r.distance),
        )
    parts: list = [header, table]
    if len(rows) > max_rows:
        rest = rows[max_rows:]
        worst = max((r.distance for r in rest if r.distance is not None), default=None)
        parts.append(Text(f"… {len(rest)} more agents ({sum(r.alive for r in rest)} alive), worst dist {_fmt(worst)}",
                          style="dim"))
    footer_styles: dict[str | None, str] = {
        "converged": "bold green", "inconsistent": "bold red", "timeout": "bold yellow",
    }
    footer_style = footer_styles.get(snap.verdict, "")
    parts.append(Text(snap.diagnosis, style=footer_style))
    for event in snap.events[-2:]:
        parts.append(Text(event, style="dim"))
    return Group(*parts)


def render_text(snap: Snapshot, width: int = 80) -> str:
    """The dashboard as plain text (for tests and logs)."""
    console = Console(width=width, record=True, file=open("/dev/null", "w"), color_system=None)
    console.print(render(snap))
    return console.export_text()


class Dashboard:
    """Live terminal view, refreshed by :meth:`update`."""

    def __init__(self) -> None:
        self._live = Live(auto_refresh=False, screen=False, transient=False)

    def __enter__(self) -> Dashboard:
        self._live.__enter__()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self._live.__exit__(exc_type, exc, traceback)

    def update(self, snap: Snapshot) -> None:
        self._live.update(render(snap), refresh=True)
