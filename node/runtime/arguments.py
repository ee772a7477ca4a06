"""Argument types of the command line: every number and path is checked before the work starts.

Each is an argparse ``type``: a bad value is argparse's usage error — one line naming the flag, exit
code 2 — raised while parsing, so a command never runs for a minute to fail on a typo at the end.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn


def number(low: float | None = None, high: float | None = None, *, low_open: bool = False,
           high_open: bool = False, integer: bool = False) -> Callable[[str], float]:
    """A finite number (an integer with ``integer``) in the range given (open at the ends asked)."""
    left = "(" if low_open or low is None else "["
    right = ")" if high_open or high is None else "]"
    span = f"{left}{'-∞' if low is None else f'{low:g}'}, {'∞' if high is None else f'{high:g}'}{right}"
    kind = "an integer" if integer else "a number"

    def parse(text: str) -> float:
        try:
            value: float = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {kind} in {span}, got {text!r}") from None
        inside = math.isfinite(value)
        if low is not None:
            inside &= value > low if low_open else value >= low
        if high is not None:
            inside &= value < high if high_open else value <= high
        if not inside:
            raise argparse.ArgumentTypeError(f"expected {kind} in {span}, got {text}")
        return value

    parse.__name__ = "integer" if integer else "number"  # argparse names the type in its messages
    return parse


positive = number(0.0, low_open=True)
non_negative = number(0.0)
positive_int = number(1, integer=True)
non_negative_int = number(0, integer=True)
probability = number(0.0, 1.0)
fraction_below_one = number(0.0, 1.0, high_open=True)


def _writable_dir(folder: Path) -> bool:
    return folder.is_dir() and os.access(folder, os.W_OK | os.X_OK)


def output_file(text: str) -> str:
    """A file to write: not a folder, in a folder that exists and is writable."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder, expected a file to write")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: folder {folder} does not exist")
    if not _writable_dir(folder) or (path.exists() and not os.access(path, os.W_OK)):
        raise argparse.ArgumentTypeError(f"{text}: cannot write there (permission denied)")
    return text


def output_file_ending(*suffixes: str) -> Callable[[str], str]:
    """:func:`output_file` whose name must end in one of ``suffixes`` (the format is chosen by it)."""

    def check(text: str) -> str:
        if not text.lower().endswith(suffixes):
            raise argparse.ArgumentTypeError(f"{text}: must name a {' or '.join(suffixes)} file")
        return output_file(text)

    return check


def output_dir(text: str) -> str:
    """A folder to write into: one that exists and is writable, or a new one in a writable folder."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} exists and is not a folder")
    if path.is_dir():
        if not _writable_dir(path):
            raise argparse.ArgumentTypeError(f"{text}: cannot write there (permission denied)")
        return text
    parent = path.parent if str(path.parent) else Path(".")
    while not parent.exists() and parent != parent.parent:  # mkdir -p: the first folder that exists
        parent = parent.parent
    if not _writable_dir(parent):
        raise argparse.ArgumentTypeError(f"{text}: cannot create it in {parent} (not a writable folder)")
    return text


class Parser(argparse.ArgumentParser):
    """argparse with a one-line usage error (exit code 2) instead of the usage block."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")
