"""Flags that two estimator families both declare (``--robust``, ``--threshold``): one flag on the agent's
parser with both families' choices, each family refusing the other's values with one line."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import pytest

from swarmpose.errors import SwarmposeError
from swarmpose.gauss_newton import make_estimator
from swarmpose.runtime.flags import add_flags, flag
from swarmpose.runtime.settings import AgentSettings


def _agent_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(exit_on_error=False)
    AgentSettings.add_arguments(parser)
    return parser


def test_the_agent_parser_has_one_robust_flag_with_both_families_choices() -> None:
    parser = _agent_parser()
    (action,) = [a for a in parser._actions if "--robust" in a.option_strings]
    assert list(action.choices or ()) == ["none", "pairwise", "gnc-tls"]
    consensus = AgentSettings.from_namespace(parser.parse_args(["--robust", "pairwise", "--threshold", "30"]))
    assert consensus.options().robust == "pairwise" and consensus.options().threshold == 30.0
    gn = AgentSettings.from_namespace(parser.parse_args(["--estimator", "gauss-newton", "--robust", "gnc-tls"]))
    assert gn.options().robust == "gnc-tls"
    # the child's command line gives the same options back
    again = AgentSettings.from_namespace(parser.parse_args(gn.argv()))
    assert again.options() == gn.options()
    with pytest.raises(argparse.ArgumentError):
        parser.parse_args(["--robust", "gnc-gm"])


def test_a_family_refuses_the_other_familys_rule() -> None:
    parser = _agent_parser()
    gn = AgentSettings.from_namespace(parser.parse_args(["--estimator", "gauss-newton", "--robust", "pairwise"]))
    with pytest.raises(SwarmposeError, match="consensus estimator's; gauss-newton takes gnc-tls"):
        make_estimator(None, gn.options())  # type: ignore[arg-type]  # refused before the data is read


@dataclass(frozen=True)
class _A:
    x: str = flag("a", "--x", "first", choices=("a", "b"))


@dataclass(frozen=True)
class _B:
    x: str = flag("a", "--x", "second", choices=("a", "c"))


@dataclass(frozen=True)
class _C:
    y: str = flag("a", "--x", "another field")


def test_merging_unites_choices_and_helps_and_refuses_two_fields_on_one_flag() -> None:
    parser = argparse.ArgumentParser()
    add_flags(parser, _A)
    add_flags(parser, _B)
    (action,) = [a for a in parser._actions if "--x" in a.option_strings]
    assert list(action.choices or ()) == ["a", "b", "c"] and action.help == "first; second"
    with pytest.raises(ValueError, match="two different fields"):
        add_flags(parser, _C)
