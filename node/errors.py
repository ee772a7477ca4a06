"""The small exception hierarchy of swarmpose.

Every error a user can cause by bad input derives from :class:`SwarmposeError`; the CLI
prints its message on one line and exits non-zero, without a traceback.
"""

from __future__ import annotations

from pathlib import Path


class SwarmposeError(Exception):
    """Base class of every error swarmpose reports to its user."""


class InputError(SwarmposeError):
    """Malformed input file; the message names the file and, where known, the line."""

    def __init__(self, path: str, line: int | None, what: str) -> None:
        self.path = str(path)
        self.line = line
        self.what = what
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {what}")


class GeometryError(SwarmposeError):
    """A value that is not a valid rotation, quaternion or pose."""


class DisconnectedGraphError(SwarmposeError):
    """The measurement graph has more than one connected component."""

    def __init__(self, components: list[list[int]], source: str | None = None) -> None:
        self.components = components
        shown = "; ".join(_describe_component(c) for c in components[:5])
        more = f"; and {len(components) - 5} more" if len(components) > 5 else ""
        prefix = f"{source}: " if source else ""
        super().__init__(
            f"{prefix}measurement graph is disconnected: {len(components)} components ({shown}{more})"
        )


def _describe_component(vertices: list[int]) -> str:
    if len(vertices) <= 6:
        return "{" + ", ".join(str(v) for v in vertices) + "}"
    return f"{{{vertices[0]}, {vertices[1]}, ..., {vertices[-1]}}} ({len(vertices)} vertices)"


def read_text(path: str | Path, named: str) -> str:
    """The text of a file the user named (``named``: how, e.g. ``"--acl FILE"``'s flag), or a one-line
    :class:`SwarmposeError` saying it does not exist or cannot be read."""
    try:
        return Path(path).read_text()
    except FileNotFoundError:
        raise SwarmposeError(f"{named} {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SwarmposeError(f"{named} {path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
