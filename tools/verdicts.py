"""A team's verdict as an exit code, and the result every team-running function returns.

The codes are the contract of ``observe``, ``spawn``, ``demo`` and ``simulate`` (README,
"Observer report"); 1 is an error (a one-line message), 2 also argparse's usage error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

EXIT_CONVERGED, EXIT_INCONSISTENT, EXIT_TIMEOUT = 0, 2, 3
EXIT_BY_VERDICT = {"converged": EXIT_CONVERGED, "inconsistent": EXIT_INCONSISTENT, "timeout": EXIT_TIMEOUT}


@dataclass(frozen=True)
class TeamResult:
    """What observing (or spawning) a team gave: the verdict's exit code and the observer's report."""

    exit_code: int
    report: dict[str, Any]
