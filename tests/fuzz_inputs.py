"""Generated and mutated input files for the file-reader fuzz tests (tests/test_fuzz_readers.py).

Every input starts from a valid file and goes through up to a few mutations drawn by hypothesis:

* text mutations (any format): truncation, bit flips, inserted or deleted bytes, binary junk,
  an empty file, a byte-order mark, other line ends (``\\r``, ``\\r\\n``, the separators
  ``str.splitlines`` also splits on), lines dropped, duplicated, swapped and moved, tokens
  swapped, dropped, added or replaced by hostile ones (huge, NaN, infinite and subnormal numbers,
  integers of thousands of digits, Unicode digits, words of the format in the wrong place, NUL and
  other control characters, right-to-left marks, non-BMP characters);
* tree mutations (JSON documents, before the text ones): a value replaced by one of the wrong type
  or a hostile number, a key or a list entry removed, an extra key, a duplicated key (both kept in
  the text), duplicated and shuffled list entries, values moved between fields, deep nesting.

The budget (examples per reader family) is ``SWARMPOSE_FUZZ_EXAMPLES`` (default
:data:`DEFAULT_EXAMPLES`, for the fast suite); generation is derandomized, so a run is repeatable.
:func:`outcome` runs a reader on one file and gives the reason it was rejected (the first words
of its one-line message), or ``accepted``; anything else — another exception, a message on several
lines or not naming the file, a warning (it would print on stderr too) — fails the test.
"""

from __future__ import annotations

import copy
import json
import math
import os
import re
import warnings
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, Phase, settings
from hypothesis import strategies as st

from swarmpose.errors import SwarmposeError

DEFAULT_EXAMPLES = 400
EXAMPLES = int(os.environ.get("SWARMPOSE_FUZZ_EXAMPLES", DEFAULT_EXAMPLES))

# Repeatable runs, no example database, no deadline (the machine is shared), no shrinking of the
# passing examples' budget: the default hypothesis settings of every fuzz test.
FUZZ_SETTINGS = settings(max_examples=EXAMPLES, derandomize=True, database=None, deadline=None,
                         phases=(Phase.explicit, Phase.generate, Phase.shrink),
                         suppress_health_check=list(HealthCheck))

HOSTILE_NUMBERS = [
    "nan", "NaN", "-nan", "inf", "-inf", "Infinity", "-Infinity", "1e309", "-1e309", "1e308", "1.7976931348623157e308",
    "4.9e-324", "1e-320", "-0", "-0.0", "0", "-1", "1.5", "0.5", "2147483648", "9223372036854775808",
    "-9223372036854775809", "18446744073709551616", "9" * 40, "9" * 5000, "1" + "0" * 400, "1_000", "0x1F", "0b1",
    "1e", "--1", "+-1", "1.0.0", ".", "+1", ".5", "5.", "１２", "٣", "²", "½", "1e+", "1E5", "0777",
]
HOSTILE_WORDS = [
    "", "x", "true", "false", "null", "None", "[]", "{}", "[", "]", "{", "}", '"', "'", ",", ":", "=", "#", "//", "/*",
    "\\", "é", "ß", "𝔘", "\u202e", "\u200b", "\x00", "\ufeff", "\x0b", "\x0c", "\x1c", "\x1d", "\x1e", "\x85",
    "\u2028", "\u2029", "\t", "\r",
]
LINE_ENDS = ["\r\n", "\r", "\x0b", "\x0c", "\x1c", "\x1e", "\x85", "\u2028", "\n\n"]
_TOKEN = re.compile(rb"[^\s,:\[\]{}=]+")


def hostile_tokens(*format_words: str) -> list[str]:
    """Replacement tokens: hostile numbers and words, and the format's own words (tags, keys) for
    tokens in the wrong place."""
    return HOSTILE_NUMBERS + HOSTILE_WORDS + list(format_words)


# -- text mutations -------------------------------------------------------------------------------------------

def _position(draw: Any, data: bytes) -> int:
    return draw(st.integers(0, len(data)))


def _truncate(draw: Any, data: bytes, tokens: list[str]) -> bytes:
    return data[:_position(draw, data)]


def _flip(draw: Any, data: bytes, tokens: list[str]) -> bytes:
    if not data:
        return data
    b = bytearray(data)
    b[draw(st.integers(0, len(b) - 1))] ^= 1 << draw(st.integers(0, 7))
    return bytes(b)


def _insert_bytes(draw: Any, data: bytes, tokens: list[str]) -> bytes:
    at = _position(draw, data)
    return data[:at] + draw(st.binary(min_size=1, max_size=16)) + data[at:]


def _insert_text(draw: Any, data: bytes, tokens: list[str]) -> bytes:
    at = _position(draw, data)
    return data[:at] + draw(st.text(min_size=1, max_size=8)).encode("utf-8", "surrogatepass") + data[at:]


def _delete_span(draw: Any, data: bytes, tokens: list[str]) -> bytes:
    at = _position(draw, data)
    return data[:at] + data[at + draw(st.integers(1, 64)):]


def _whole(draw: Any, data: bytes, tokens: list[str]) -> bytes:
    kind = draw(st.integers(0, 5))
    if kind == 0:
        return b""
    if kind == 1:
        return draw(st.binary(max_size=256))
    if kind == 2:
        return b"\xef\xbb\xbf" + data
    if kind == 3:
        return data + data
    if kind == 4:
        return data.decode("utf-8", "replace").encode("utf-16")
    return b" \n\t\n# \n"


def _line_ends(draw: Any, data: bytes, tokens: list[str]) -> bytes:
    return data.replace(b"\n", draw(st.sampled_from(LINE_ENDS)).encode())


def _lines(data: bytes) -> list[bytes]:
    return data.splitlines(keepends=True)


def _line_op(draw: Any, data: bytes, tokens: list[str]) -> bytes:
    lines = _lines(data)
    if not lines:
        return data
    k = draw(st.integers(0, len(lines) - 1))
    kind = draw(st.integers(0, 3))
    if kind == 0:
        del lines[k]
    elif kind == 1:
        lines.insert(draw(st.integers(0, len(lines))), lines[k])
    elif kind == 2:
        other = draw(st.integers(0, len(lines) - 1))
        lines[k], lines[other] = lines[other], lines[k]
    else:
        lines.insert(draw(st.integers(0, len(lines))), lines.pop(k))
    return b"".join(lines)


def _spans(data: bytes) -> list[tuple[int, int]]:
    return [m.span() for m in _TOKEN.finditer(data)]


def _replace_token(draw: Any, data: bytes, tokens: list[str]) -> bytes:
    spans = _spans(data)
    new = draw(st.sampled_from(tokens)).encode("utf-8", "surrogatepass")
    if not spans:
        return data + new
    a, b = draw(st.sampled_from(spans))
    return data[:a] + new + data[b:]


def _replace_in_line(draw: Any, data: bytes, tokens: list[str]) -> bytes:
    """A hostile token in place of one of a line's (lines drawn evenly: short lines are hit as often as long)."""
    lines = _lines(data)
    if not lines:
        return data
    k = draw(st.integers(0, len(lines) - 1))
    lines[k] = _replace_token(draw, lines[k], tokens)
    return b"".join(lines)


def _add_token(draw: Any, data: bytes, tokens: list[str]) -> bytes:
    spans = _spans(data)
    at = draw(st.sampled_from(spans))[1] if spans else 0
    return data[:at] + b" " + draw(st.sampled_from(tokens)).encode("utf-8", "surrogatepass") + data[at:]


def _drop_token(draw: Any, data: bytes, tokens: list[str]) -> bytes:
    spans = _spans(data)
    if not spans:
        return data
    a, b = draw(st.sampled_from(spans))
    return data[:a] + data[b:]


def _swap_tokens(draw: Any, data: bytes, tokens: list[str]) -> bytes:
    spans = _spans(data)
    if len(spans) < 2:
        return data
    (a, b), (c, e) = sorted([draw(st.sampled_from(spans)), draw(st.sampled_from(spans))])
    if b > c:
        return data
    return data[:a] + data[c:e] + data[b:c] + data[a:b] + data[e:]


TEXT_MUTATIONS: list[Callable[[Any, bytes, list[str]], bytes]] = [
    _truncate, _flip, _insert_bytes, _insert_text, _delete_span, _whole, _line_ends, _line_op, _line_op,
    _replace_token, _replace_token, _replace_in_line, _replace_in_line, _add_token, _drop_token, _swap_tokens,
]


@st.composite
def mutated_text(draw: Any, bases: list[bytes], tokens: list[str], max_mutations: int = 4) -> bytes:
    """A valid file of ``bases`` after 0 to ``max_mutations`` text mutations."""
    data = draw(st.sampled_from(bases))
    for _ in range(draw(st.integers(0, max_mutations))):
        data = draw(st.sampled_from(TEXT_MUTATIONS))(draw, data, tokens)
    return data


# -- tree mutations of JSON documents ------------------------------------------------------------------------

class Pairs(tuple):
    """A JSON object written from its ``(key, value)`` pairs, so that a key may appear twice (a leaf
    for the later mutations)."""


class Deep(int):
    """A list nested ``self`` deep around a 0, written as text (the document tree stays shallow)."""


HOSTILE_VALUES: list[Any] = [
    None, True, False, 0, -1, 1, 2, 1.5, -0.0, 2**31, 2**63, -(2**63) - 1, 2**64, 10**30, 10**400, math.nan, math.inf,
    -math.inf, 1e308, 5e-324, "", "x", "0", "1.5", "é\u0000\u202e", "𝔘" * 3, [], {}, [[]], [None], [1, 2, 3],
    [0.0] * 9, [[1.0, 0.0, 0.0]] * 3, {"a": 1}, {"t": [0, 0, 0]}, Deep(50), Deep(100_000), [0] * 5000, "x" * 10000,
]


def _hostile(draw: Any, *more: Any) -> Any:
    """A fresh copy of a hostile value (or of one of ``more``): documents are mutated in place."""
    return copy.deepcopy(draw(st.sampled_from([*HOSTILE_VALUES, *more])))


def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    """Every node's path (keys and indices) in a parsed document, the root first."""
    out = [prefix]
    if isinstance(doc, dict):
        for key, value in doc.items():
            out += _paths(value, (*prefix, key))
    elif isinstance(doc, list):
        for k, value in enumerate(doc):
            out += _paths(value, (*prefix, k))
    return out


def _get(doc: Any, path: tuple) -> Any:
    for key in path:
        doc = doc[key]
    return doc


def _set(doc: Any, path: tuple, value: Any) -> Any:
    if not path:
        return value
    _get(doc, path[:-1])[path[-1]] = value
    return doc


def _tree_mutation(draw: Any, doc: Any) -> Any:
    paths = _paths(doc)
    path = draw(st.sampled_from(paths))
    node = _get(doc, path)
    kind = draw(st.integers(0, 8))
    if kind <= 2:  # a wrong type or a hostile number
        return _set(doc, path, _hostile(draw))
    if kind == 3 and path:  # remove a key or an entry
        parent = _get(doc, path[:-1])
        if isinstance(parent, dict | list):
            del parent[path[-1]]
        return doc
    if kind == 4 and isinstance(node, dict):  # an extra key
        key = draw(st.sampled_from(["extra", "", "é", "format", "id", "t", "R", "v", *map(str, node)] or ["extra"]))
        node[key] = _hostile(draw)
        return doc
    if kind == 5 and isinstance(node, dict) and node:  # a key twice (the last one wins for json.loads)
        pairs = list(node.items())
        key = draw(st.sampled_from(list(node)))
        pairs.insert(draw(st.integers(0, len(pairs))), (key, _hostile(draw, node[key])))
        return _set(doc, path, Pairs(pairs))
    if kind == 6 and isinstance(node, list) and node:  # an entry twice, or the entries shuffled
        if draw(st.booleans()):
            node.insert(draw(st.integers(0, len(node))), copy.deepcopy(node[draw(st.integers(0, len(node) - 1))]))
        else:
            node[:] = draw(st.permutations(node))
        return doc
    if kind == 7:  # another node's value here (type confusion between fields)
        other = _get(doc, draw(st.sampled_from(paths)))
        return _set(doc, path, copy.deepcopy(other))
    if isinstance(node, float):  # scale a number
        return _set(doc, path, node * draw(st.sampled_from([-1.0, 0.0, 1e-300, 1e300, 1.0000001])))
    if isinstance(node, int) and not isinstance(node, bool):
        return _set(doc, path, node * draw(st.sampled_from([-1, 0, 2**32, 10**20, 10**400])))
    return doc


def dumps(doc: Any) -> str:
    """JSON text of ``doc`` (NaN and Infinity as Python writes them, :class:`Pairs` with their repeats)."""
    if isinstance(doc, Pairs):
        return "{" + ",".join(f"{json.dumps(str(k))}:{dumps(v)}" for k, v in doc) + "}"
    if isinstance(doc, dict):
        return "{" + ",".join(f"{json.dumps(str(k))}:{dumps(v)}" for k, v in doc.items()) + "}"
    if isinstance(doc, list):
        return "[" + ",".join(dumps(v) for v in doc) + "]"
    if isinstance(doc, Deep):
        return "[" * doc + "0" + "]" * doc
    return json.dumps(doc)


@st.composite
def mutated_json(draw: Any, bases: list[str], tokens: list[str], max_mutations: int = 3) -> bytes:
    """A valid JSON document of ``bases`` after 0 to ``max_mutations`` tree mutations, then (sometimes)
    text mutations of its text."""
    doc = json.loads(draw(st.sampled_from(bases)))
    for _ in range(draw(st.integers(0, max_mutations))):
        doc = _tree_mutation(draw, doc)
    data = dumps(doc).encode("utf-8", "surrogatepass")
    if draw(st.integers(0, 2)) == 0:
        for _ in range(draw(st.integers(1, 3))):
            data = draw(st.sampled_from(TEXT_MUTATIONS))(draw, data, tokens)
    return data


# -- running a reader -----------------------------------------------------------------------------------------

_NUMBER = re.compile(r"(?<![\w.])[-+]?\d[\d.e+-]*\b")
_QUOTED = re.compile(r"'[^']*'|\"[^\"]*\"")
_FIELD = re.compile(r"^[\w.\[\]/-]+:$")


def reason(message: str, path: str) -> str:
    """The kind of a rejection: its message without the file, line, field and the values quoted or
    numbered in it, cut to the first words."""
    text = message.replace(path, "", 1).lstrip(":")
    text = re.sub(r"^\d+:", "", text).strip()
    words = text.split()
    while words and _FIELD.match(words[0]):
        words = words[1:]
    text = _QUOTED.sub("…", " ".join(words[:5]))
    return _NUMBER.sub("N", text).rstrip(":,") or "(empty)"


def outcome(read: Callable[[str], Any], path: Path, data: bytes) -> str:
    """Write ``data`` to ``path`` and read it: ``accepted``, or the reason of the one-line swarmpose
    error it was rejected with.  Any other exception, or a message on several lines or not naming
    the file, propagates (and fails the hypothesis test that called this)."""
    path.write_bytes(data)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            read(str(path))
        except SwarmposeError as exc:
            result = reason(check_message(exc, str(path)), str(path))
        else:
            result = "accepted"
    assert not caught, f"warnings on stderr: {[str(w.message) for w in caught]}"
    return result


def check_message(exc: SwarmposeError, path: str) -> str:
    """The message of a rejection, asserted to be one line naming the file."""
    message = str(exc)
    assert "\n" not in message and "\r" not in message, f"message on several lines: {message!r}"
    assert path in message, f"message does not name the file: {message!r}"
    return message


def report(name: str, counts: Counter[str], top: int = 12) -> str:
    """``<name> fuzz: N inputs, accepted A, rejected {reason: count, ...}`` (the most frequent reasons)."""
    total = sum(counts.values())
    rejected = {k: v for k, v in counts.most_common() if k != "accepted"}
    shown = dict(list(rejected.items())[:top])
    rest = sum(rejected.values()) - sum(shown.values())
    more = f", and {rest} more in {len(rejected) - len(shown)} other reasons" if rest else ""
    return (f"{name} fuzz: {total} inputs, accepted {counts['accepted']}, rejected {sum(rejected.values())} "
            f"by reason {shown}{more}")
