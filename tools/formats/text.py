"""The text of an input file and its data lines, shared by the readers of every format."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from swarmpose.errors import InputError


def read_text(path: str) -> str:
    """The file's text, or a one-line :class:`InputError` naming the file."""
    try:
        return Path(path).read_text()
    except OSError as exc:
        raise InputError(path, None, f"cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise InputError(path, None, "not a text file") from None


def data_lines(text: str) -> Iterator[tuple[int, list[str]]]:
    """``(line number, whitespace-separated tokens)`` of every line that is not blank once its
    ``#`` comment (whole line or trailing) is removed."""
    for lineno, raw in enumerate(text.splitlines(), start=1):
        tokens = raw.split("#", 1)[0].split()
        if tokens:
            yield lineno, tokens
