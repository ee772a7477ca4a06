"""The small exception hierarchy of swarmpose.

Every error a user can cause by bad input derives from :class:`SwarmposeError`; the CLI
prints its message on one line and exits non-zero, without a traceback.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


class SwarmposeError(Exception):
    """Base class of every error swarmpose reports to its user."""


class UsageError(SwarmposeError):
    """Flags that parse but do not go together (another estimator family's flag or value): the CLI's
    usage error, one line, exit code 2, like argparse's own."""


class InputError(SwarmposeError):
    """Malformed input file; the message names the file and, where known, the line."""

    def __init__(self, path: str, line: int | None, what: str) -> None:
        self.path = str(path)
        self.line = line
        self.what = what
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {what}")


class NotJSONError(InputError):
    """A file that is not JSON text at all (where that is a way of telling file kinds apart)."""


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


def shown(value: object, limit: int = 60) -> str:
    """A value read from a file, for a message: its ``repr`` cut to ``limit`` characters (a file's value
    may be megabytes long, an integer too long for ``repr``, a list nested too deep for it)."""
    if isinstance(value, int) and value.bit_length() > 4 * limit:
        return f"an integer of about {int(value.bit_length() * 0.30103) + 1} digits"
    try:
        text = repr(value)
    except (ValueError, RecursionError):
        return f"a {type(value).__name__}"
    return text if len(text) <= limit else f"{text[:limit - 3]}..."


class _DuplicateKey(ValueError):
    """A key written twice in one JSON object."""


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """An object's members, refusing a key written twice (``json`` would keep the last one silently)."""
    doc: dict[str, Any] = {}
    for key, value in pairs:
        if key in doc:
            raise _DuplicateKey(f"key {key!r} appears twice in one object")
        doc[key] = value
    return doc


def parse_json(text: str, path: str) -> Any:
    """The JSON document of a file the user named (NaN and Infinity read as Python reads them), or a
    one-line :class:`InputError` naming the file: :class:`NotJSONError` (with the line) for a syntax
    error or nesting deeper than the interpreter's recursion limit, and :class:`InputError` for a key
    given twice in one object (``json.loads`` would silently keep the last value) and for a number of
    more digits than Python converts (a ``ValueError`` that is not a syntax error)."""
    try:
        return json.loads(text, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as exc:
        raise NotJSONError(path, exc.lineno, f"not valid JSON: {exc.msg}") from None
    except RecursionError:
        raise NotJSONError(path, None, "not valid JSON: nested too deeply") from None
    except _DuplicateKey as exc:
        raise InputError(path, None, f"not valid JSON: {exc}") from None
    except ValueError:
        raise InputError(path, None, "not valid JSON: a number has more digits than can be converted") from None
