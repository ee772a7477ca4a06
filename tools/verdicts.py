"""A team's verdict as an exit code, and the result every team-running function returns.

The codes are the contract of every command (README, "Exit codes"): 0 converged, 1 an error (a
one-line message), 2 a usage error (argparse: a bad flag or value; or flags that do not go together,
:class:`~swarmpose.errors.UsageError`), 3 timeout (or not converged within the budget), 4 inconsistent
measurements / diverging.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from swarmpose.problem.graph import PoseGraph

EXIT_CONVERGED, EXIT_ERROR, EXIT_USAGE, EXIT_TIMEOUT, EXIT_INCONSISTENT = 0, 1, 2, 3, 4
EXIT_BY_VERDICT = {"converged": EXIT_CONVERGED, "inconsistent": EXIT_INCONSISTENT, "timeout": EXIT_TIMEOUT}
EXIT_CODES_EPILOG = ("exit codes: 0 converged, 1 error, 2 usage error, 3 timeout (not converged in time), "
                     "4 inconsistent measurements / diverging")


@dataclass(frozen=True)
class TeamResult:
    """What running a team gave: the verdict's exit code, the report, and the graph it was judged on."""

    exit_code: int
    report: dict[str, Any]
    graph: PoseGraph | None = None  # the measurement graph the report's poses lie on (vertex ids = pose ids)
