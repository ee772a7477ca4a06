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
    """Add the flags of ``cls``'s fields to ``parser`` (``defaults`` override the dataclass defaults).

    A flag the parser already has from another options class (two estimator families' ``--robust``)
    is declared once: the same field name, its choices the union of both (each family refuses the
    values that are not its own when it builds its options), its help both helps."""
    groups: dict[str, argparse._ArgumentGroup] = {}
    for field, spec in _flags(cls):
        if _merged(parser, field, spec):
            continue
        target = parser
        if spec.group is not None:
            target = groups.setdefault(spec.group, parser.add_argument_group(spec.group))
        default = (defaults or {}).get(field.name, field.default)
        if spec.switch:
            target.add_argument(spec.name, dest=field.name, action="store_true", help=spec.help)
            continue
        target.add_argument(spec.name, dest=field.name, default=default, type=spec.parse or _parse_type(field),
                            choices=spec.choices, metavar=spec.metavar, help=spec.help)


def _merged(parser: argparse.ArgumentParser | argparse._ArgumentGroup, field: dataclasses.Field[Any],
            spec: Flag) -> bool:
    """Merge ``spec`` into the parser's flag of the same name, if it has one (see :func:`add_flags`)."""
    existing = parser._option_string_actions.get(spec.name)
    if existing is None:
        return False
    if existing.dest != field.name:
        raise ValueError(f"{spec.name} is declared for two different fields: {existing.dest} and {field.name}")
    if existing.choices is not None and spec.choices is not None:
        existing.choices = [*existing.choices, *(c for c in spec.choices if c not in existing.choices)]
    existing.help = f"{existing.help}; {spec.help}"
    return True


def flag_fields(cls: type) -> list[tuple[dataclasses.Field[Any], Flag]]:
    """The fields of ``cls`` that have a flag, each with its :class:`Flag`."""
    return _flags(cls)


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
