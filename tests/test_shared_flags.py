"""Flags that two estimator families both declare (``--robust``, ``--threshold``): one flag on the agent's
parser with both families' choices, each family refusing the other's values with one line."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from swarmpose.errors import SwarmposeError, UsageError
from swarmpose.gauss_newton import make_estimator
from swarmpose.gauss_newton.options import GaussNewtonOptions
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


def test_a_family_refuses_the_other_familys_rule_when_built_without_the_parser() -> None:
    with pytest.raises(SwarmposeError, match="consensus estimator's; gauss-newton takes gnc-tls"):
        make_estimator(None, GaussNewtonOptions(robust="pairwise"))  # type: ignore[arg-type]  # before the data


@pytest.mark.parametrize(("flags", "says"), [
    (["--estimator", "gauss-newton", "--robust", "pairwise"], "--robust pairwise is not the gauss-newton"),
    (["--estimator", "consensus", "--robust", "gnc-tls"], "--robust gnc-tls is not the consensus"),
    (["--estimator", "consensus", "--trust-odometry"], "--trust-odometry is the gauss-newton estimator's flag"),
    (["--estimator", "gauss-newton", "--noise-t", "0.1"], "--noise-t is the consensus estimator's flag"),
])
def test_agent_and_spawn_refuse_the_other_familys_rules_with_a_usage_error(
        run_cli: Callable[..., tuple[int, str, str]], scenario_file: Callable[..., Path], flags: list[str],
        says: str) -> None:
    path = scenario_file()
    with pytest.raises(UsageError, match=says):
        AgentSettings.from_namespace(_agent_parser().parse_args(flags))
    for command in (["spawn", path, "--timeout", "5"], ["agent", "--scenario", path, "--id", "0"]):
        code, out, err = run_cli(*command, *flags)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and says in lines[0] and "Traceback" not in err, (command, err)
        assert out == ""


def test_each_familys_own_robust_flags_are_accepted() -> None:
    parser = _agent_parser()
    for flags in (["--robust", "pairwise", "--threshold", "30", "--noise-t", "0.1"],
                  ["--estimator", "gauss-newton", "--robust", "gnc-tls", "--threshold", "9", "--trust-odometry"]):
        settings = AgentSettings.from_namespace(parser.parse_args(flags))
        assert settings.options().threshold in (30.0, 9.0)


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
