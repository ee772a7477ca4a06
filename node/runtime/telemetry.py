"""Per-iteration telemetry CSV of an agent (``--telemetry DIR``), the columns dpgo_ros logs.

One file per agent, ``agent_<id>.csv``, appended to (a restarted agent continues it), with
a header when new.  Rows are buffered and flushed at most every second so that logging
never slows the loop noticeably.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

from swarmpose.errors import SwarmposeError
from swarmpose.runtime.wire import REASONS

DROP_REASONS = (*REASONS, "unknown_sender", "injected_loss")
COLUMNS = ("agent_id", "incarnation", "iteration", "wall_time", "iteration_time_s", "bytes_received",
           "messages_received", "messages_dropped", *(f"dropped_{r}" for r in DROP_REASONS),
           "neighbours_alive", "neighbours_stale", "local_residual")
FLUSH_S = 1.0


class Telemetry:
    """Appends one row per iteration to ``DIR/agent_<id>.csv``."""

    def __init__(self, directory: str, agent: int, incarnation: int) -> None:
        path = Path(directory)
        try:
            path.mkdir(parents=True, exist_ok=True)
            self.path = path / f"agent_{agent}.csv"
            new = not self.path.exists() or self.path.stat().st_size == 0
            self._file = open(self.path, "a", newline="")
        except OSError as exc:
            raise SwarmposeError(f"--telemetry {directory}: {exc.strerror}") from None
        self._writer = csv.writer(self._file)
        if new:
            self._writer.writerow(COLUMNS)
        self.agent, self.incarnation = agent, incarnation
        self._last_flush = time.monotonic()

    def row(self, iteration: int, iteration_time_s: float, counters: dict, injected: int, alive: int, stale: int,
            residual: float) -> None:
        dropped = dict(counters["dropped"], injected_loss=injected)
        self._writer.writerow([
            self.agent, self.incarnation, iteration, f"{time.time():.6f}", f"{iteration_time_s:.6g}",
            counters["bytes"], counters["received"], sum(dropped.values()),
            *(dropped.get(r, 0) for r in DROP_REASONS), alive, stale, f"{residual:.6g}",
        ])
        now = time.monotonic()
        if now - self._last_flush >= FLUSH_S:
            self._file.flush()
            self._last_flush = now

    def close(self) -> None:
        self._file.close()
