"""Zenoh's errors as one line for the user: what failed and Zenoh's own words, without Rust source paths.

zenoh-python 1.x raises ``zenoh.ZError`` whose text is the Rust error chain, every link ending with
its source location (``... at /root/.cargo/git/checkouts/zenoh-…/io/zenoh-link-commons/src/lib.rs:62.``).
A configuration error is wrapped in Rust debug forms — ``Json5Err(Message { msg: "…", location:
Some(Location { line: 1, column: 2 }) })``, ``JSON error: Message { … }``, ``Str("unknown key")`` —
and a JSON5 syntax error is the parser's diagnostic on several lines (`` --> 1:28 | … | ^--- | =
expected identifier or string``).  :func:`zenoh_message` keeps the words (``msg``, the parser's
expectation) and the position in the text parsed, and drops the rest; :func:`zenoh_errors` turns a
``ZError`` raised in its block into a one-line :class:`~swarmpose.errors.SwarmposeError` saying what
failed.  Every place where a Zenoh call can fail on what the user gave (configuration files, flags,
endpoints) goes through them: :mod:`swarmpose.runtime.zconfig` (reading, building and opening) and
the agent, router and observer sessions.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import zenoh

from swarmpose.errors import SwarmposeError

# " at /path/to/file.rs:62." — the source location closing each link of a Rust error chain.
_LOCATION = re.compile(r"\s+at\s+\S+?\.rs:\d+(?::\d+)?\.?(?=\s|\]|$|\")")
_MESSAGE = re.compile(r'Message \{ msg: "((?:[^"\\]|\\.)*)", location: (?:Some\(Location \{ line: (\d+), '
                      r"column: (\d+) \}\)|None) \}")
_STR = re.compile(r'\bStr\("((?:[^"\\]|\\.)*)"\)')
_SINGLE = re.compile(r"\bSingle\(([^()]*)\)")
_PARSER = re.compile(r"-->\s*(\d+):(\d+).*?=\s*(.*)", re.DOTALL)


@dataclass(frozen=True)
class ZenohMessage:
    """Zenoh's words and, when it gave one, the line and column in the text it parsed."""

    text: str
    line: int | None = None
    column: int | None = None


def _unescape(text: str) -> str:
    """A Rust debug string's content (``\\"`` and ``\\\\`` escapes) as it was."""
    return re.sub(r"\\(.)", r"\1", text)


def zenoh_message(exc: BaseException) -> ZenohMessage:
    """The one-line content of a Zenoh error (module docstring)."""
    text = _LOCATION.sub("", str(exc))
    line = column = None
    parsed = _PARSER.search(text)
    if parsed:
        line, column, text = int(parsed.group(1)), int(parsed.group(2)), parsed.group(3)
    message = _MESSAGE.search(text)
    if message:
        if message.group(2):
            line, column = int(message.group(2)), int(message.group(3))
        text = _LOCATION.sub("", _unescape(message.group(1)))
    text = _STR.sub(lambda m: _unescape(m.group(1)), text)
    text = _SINGLE.sub(r"\1", text).removeprefix("JSON error: ")
    return ZenohMessage(" ".join(text.split()).rstrip(".") or "unknown Zenoh error", line, column)


@contextmanager
def zenoh_errors(what: str) -> Iterator[None]:
    """Turn a ``zenoh.ZError`` raised in the block into ``SwarmposeError("<what>: <Zenoh's words>")``."""
    try:
        yield
    except zenoh.ZError as exc:
        raise SwarmposeError(f"{what}: {zenoh_message(exc).text}") from None
