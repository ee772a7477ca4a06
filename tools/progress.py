"""Progress of a long command on standard error: a live status line on a terminal, a line now and then
when piped, nothing with ``--quiet``.  Standard output stays the command's result alone."""

from __future__ import annotations

import shutil
import sys
import time
from typing import TextIO

# How often the live line is redrawn; when a piped stream gets its first line, and then how often.
TERMINAL_PERIOD_S = 0.2
PIPE_FIRST_S = 2.0
PIPE_PERIOD_S = 5.0


class Progress:
    """``update(text)`` as often as you like; ``close()`` clears the live line."""

    def __init__(self, quiet: bool = False, stream: TextIO | None = None) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.quiet = quiet
        self.live = not quiet and self.stream.isatty()
        self._started = time.monotonic()
        self._last = -float("inf")
        self._shown = 0

    def update(self, text: str, force: bool = False) -> None:
        """Show ``text``: on a terminal at most every TERMINAL_PERIOD_S (``force``: now); piped, only
        once the command has run PIPE_FIRST_S, then every PIPE_PERIOD_S (a short command stays silent)."""
        if self.quiet:
            return
        now = time.monotonic()
        if self.live:
            if not force and now - self._last < TERMINAL_PERIOD_S:
                return
        elif now - self._started < PIPE_FIRST_S or now - self._last < PIPE_PERIOD_S:
            return
        self._last = now
        if self.live:
            width = shutil.get_terminal_size((100, 20)).columns - 1
            line = text[:width]
            self.stream.write("\r" + line + " " * max(0, self._shown - len(line)))
            self._shown = len(line)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        """Clear the live line (piped output keeps its lines)."""
        if self.live and self._shown:
            self.stream.write("\r" + " " * self._shown + "\r")
            self.stream.flush()
            self._shown = 0
