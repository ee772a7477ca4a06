"""Typed options whose command-line flags are declared once, on the dataclass fields.

An options dataclass marks each field with :func:`flag`; from that one declaration come the
argparse arguments (:func:`add_flags`), the object built from parsed arguments
(:func:`from_namespace`) and the command line that reproduces it in a child process
(:func:`to_argv`) — so ``spawn`` never rebuilds an agent's flags by hand and a flag cannot be
parsed one way and passed on another.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")


@dataclasses.dataclass(frozen=True)
class Flag:
    """How one field appears on the command line: ``--name``, help, and argparse's extras."""

    name: str
    help: str
    metavar: str | None = None
    choices: tuple[str, ...] | None = None
    switch: bool = False  # a store_true flag (the field is a bool, default False)
    group: str | None = None  # the --help section it is listed in (None: the parser's own)
    parse: Callable[[str], Any] | None = None  # argparse type checking the value (default: from the annotation)


def flag(default: Any, name: str, help: str, *, metavar: str | None = None, choices: tuple[str, ...] | None = None,
         switch: bool = False, group: str | None = None, parse: Callable[[str], Any] | None = None) -> Any:
    """A dataclass field with ``default`` whose flag is ``name`` (see :class:`Flag`)."""
    spec = Flag(name, help, metavar, choices, switch, group, parse)
    return dataclasses.field(default=default, metadata={"flag": spec})


def _flags(cls: type) -> list[tuple[dataclasses.Field[Any], Flag]]:
    return [(f, f.metadata["flag"]) for f in dataclasses.fields(cls) if "flag" in f.metadata]


def _parse_type(field: dataclasses.Field[Any]) -> Any:
    """The argparse ``type`` of a field from its annotation (``float | None`` → float)."""
    text = str(field.type)
    for name, kind in (("float", float), ("int", int)):
        if text.split(" | ")[0] == name:
            return kind
    return None


def add_flags(parser: argparse.ArgumentParser | argparse._ArgumentGroup, cls: type,
              defaults: dict[str, Any] | None = None) -> None:
    """Add the flags of ``cls``'s fields to ``parser`` (``defaults`` override the dataclass defaults)."""
    groups: dict[str, argparse._ArgumentGroup] = {}
    for field, spec in _flags(cls):
        target = parser
        if spec.group is not None:
            target = groups.setdefault(spec.group, parser.add_argument_group(spec.group))
        default = (defaults or {}).get(field.name, field.default)
        if spec.switch:
            target.add_argument(spec.name, dest=field.name, action="store_true", help=spec.help)
            continue
        target.add_argument(spec.name, dest=field.name, default=default, type=spec.parse or _parse_type(field),
                            choices=spec.choices, metavar=spec.metavar, help=spec.help)


def from_namespace(cls: type[T], args: argparse.Namespace, **extra: Any) -> T:
    """An instance of ``cls`` from the parsed flags (``extra`` sets the fields without one)."""
    values = {f.name: getattr(args, f.name) for f, _ in _flags(cls) if hasattr(args, f.name)}
    return cls(**values, **extra)


def to_argv(options: Any) -> list[str]:
    """The flags that give ``options`` back when parsed (None values are left out)."""
    out: list[str] = []
    for field, spec in _flags(type(options)):
        value = getattr(options, field.name)
        if spec.switch:
            out += [spec.name] if value else []
        elif value is not None:
            out += [spec.name, str(value)]  # str of a float is its repr: exact
    return out
