"""``--lease-ms auto``: the rule's values in closed form and its flag's parsing."""

from __future__ import annotations

import argparse

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarmpose.runtime.lease import AUTO, fitting_lease_ms, lease_flag, resolve_lease_ms
from swarmpose.runtime.settings import AgentSettings


def test_the_rule_at_the_measured_points() -> None:
    # one agent on an idle host: Zenoh's usual second; a 20-agent team on 2 cores: still about that
    assert fitting_lease_ms(1, cores=2, load=0.0) == 1000
    assert fitting_lease_ms(22, cores=2, load=0.0) == 1100
    # 100 agents + router + observer on 2 idle cores: 100 ms × 51 per core, rounded up to 5.2 s
    assert fitting_lease_ms(102, cores=2, load=0.5) == 5200
    # the same team beside other work (load 20) or on 8 cores
    assert fitting_lease_ms(102, cores=2, load=20.0) == 6100
    assert fitting_lease_ms(102, cores=8, load=0.0) == 1300


@given(st.integers(1, 5000), st.integers(1, 256), st.floats(0.0, 500.0))
def test_the_rule_is_at_least_a_second_in_whole_tenths_and_monotone(processes: int, cores: int, load: float) -> None:
    lease = fitting_lease_ms(processes, cores=cores, load=load)
    assert lease >= 1000 and lease % 100 == 0
    assert lease >= 100 * (processes + load) / cores
    assert fitting_lease_ms(processes + 1, cores=cores, load=load) >= lease
    assert fitting_lease_ms(processes, cores=cores, load=load + 1.0) >= lease
    assert fitting_lease_ms(processes, cores=cores + 1, load=load) <= lease


def test_the_flag_takes_auto_or_a_positive_integer() -> None:
    assert lease_flag("auto") == AUTO and lease_flag("2500") == 2500
    for bad in ("0", "-5", "1.5", "soon", "nan"):
        with pytest.raises(argparse.ArgumentTypeError, match="expected 'auto' or an integer"):
            lease_flag(bad)
    assert resolve_lease_ms("2500", processes=100) == 2500 and resolve_lease_ms(AUTO, processes=1) >= 1000


def test_an_agent_alone_fits_its_lease_and_an_explicit_one_is_kept(monkeypatch: pytest.MonkeyPatch) -> None:
    from swarmpose.runtime import lease

    monkeypatch.setattr(lease, "host_load", lambda: 30.0)
    monkeypatch.setattr(lease, "usable_cores", lambda: 2)
    assert AgentSettings().lease_ms == AUTO
    assert AgentSettings().runtime().lease_ms == 1600  # 100 ms × (1 + 30) / 2, rounded up
    fixed = AgentSettings(lease_ms=3000)
    assert fixed.runtime().lease_ms == 3000 and fixed.argv()[fixed.argv().index("--lease-ms") + 1] == "3000"
