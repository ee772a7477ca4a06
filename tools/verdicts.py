"""A team's verdict as an exit code, and the result every team-running function returns.

The codes are the contract of every command (README, "Exit codes"): 0 converged, 1 an error (a
one-line message), 2 a usage error (argparse: a bad flag or value), 3 timeout (or not converged
within the budget), 4 inconsistent measurements / diverging.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

EXIT_CONVERGED, EXIT_ERROR, EXIT_USAGE, EXIT_TIMEOUT, EXIT_INCONSISTENT = 0, 1, 2, 3, 4
EXIT_BY_VERDICT = {"converged": EXIT_CONVERGED, "inconsistent": EXIT_INCONSISTENT, "timeout": EXIT_TIMEOUT}
EXIT_CODES_EPILOG = ("exit codes: 0 converged, 1 error, 2 usage error, 3 timeout (not converged in time), "
                     "4 inconsistent measurements / diverging")


@dataclass(frozen=True)
class TeamResult:
    """What observing (or spawning) a team gave: the verdict's exit code and the observer's report."""

    exit_code: int
    report: dict[str, Any]
