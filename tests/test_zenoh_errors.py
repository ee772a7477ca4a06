"""Zenoh's errors reach the user as one line: what failed (endpoint, configuration key or file and line)
and Zenoh's words, without the Rust source locations zenoh-python puts in every ``ZError``.

The unit tests take real ``ZError``s from the installed zenoh (configuration calls that open nothing);
the process tests run the commands with invalid or loopback addresses only.
"""

from __future__ import annotations

import socket
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh

from swarmpose.errors import SwarmposeError
from swarmpose.runtime import zconfig
from swarmpose.runtime.zerrors import zenoh_errors, zenoh_message
from tests.conftest import swarmpose_command


def _zerror(call: Callable[[], object]) -> zenoh.ZError:
    with pytest.raises(zenoh.ZError) as caught:
        call()
    return caught.value


def test_messages_of_real_zenoh_errors_lose_their_rust_locations(tmp_path):
    conf = zenoh.Config()
    bad_endpoint = _zerror(lambda: conf.insert_json5("listen/endpoints", '["garbage"]'))
    assert ".rs:" in str(bad_endpoint)  # what zenoh-python gives
    assert zenoh_message(bad_endpoint).text == (
        "Endpoints must be of the form <protocol>/<address>[?<metadata>][#<config>]: garbage")
    assert zenoh_message(_zerror(lambda: conf.insert_json5("no/such/key", "1"))).text == "unknown key"
    (tmp_path / "a.json5").write_text('{\n  mode: "client",\n  conect: {},\n}\n')
    unknown = zenoh_message(_zerror(lambda: zenoh.Config.from_file(str(tmp_path / "a.json5"))))
    assert unknown.text.startswith("unknown field `conect`, expected one of `id`, ") and unknown.line == 3
    (tmp_path / "b.json5").write_text('{mode: "client", connect: {')
    syntax = zenoh_message(_zerror(lambda: zenoh.Config.from_file(str(tmp_path / "b.json5"))))
    assert (syntax.text, syntax.line, syntax.column) == ("expected identifier or string", 1, 28)


def test_messages_of_session_errors():
    # recorded from zenoh 1.10.2 zenoh.open(): a listener on a busy port, a client that timed out
    busy = ("Can not create a new TCP listener bound to tcp/127.0.0.1:33607: [127.0.0.1:33607: Address already in use "
            "(os error 98) at /root/.cargo/git/checkouts/zenoh-9c599d5ef3e0480e/cc83980/io/zenoh-link-commons/src/"
            "tcp.rs:61.] at /root/.cargo/git/checkouts/zenoh-9c599d5ef3e0480e/cc83980/io/zenoh-links/zenoh-link-tcp/"
            "src/unicast.rs:338.")
    assert zenoh_message(zenoh.ZError(busy)).text == ("Can not create a new TCP listener bound to tcp/127.0.0.1:33607: "
                                                      "[127.0.0.1:33607: Address already in use (os error 98)]")
    timeout = ("Unable to connect to any of [Single(tcp/127.0.0.1:1)]. Timeout! at /root/.cargo/git/checkouts/"
               "zenoh-9c599d5ef3e0480e/cc83980/zenoh/src/net/runtime/orchestrator.rs:388.")
    assert zenoh_message(zenoh.ZError(timeout)).text == "Unable to connect to any of [tcp/127.0.0.1:1]. Timeout!"


def test_zenoh_errors_names_what_failed():
    with pytest.raises(SwarmposeError) as caught, zenoh_errors("router"):
        zenoh.Config().insert_json5("mode", '"tower"')
    assert str(caught.value) == "router: unknown variant `tower`, expected one of `router`, `peer`, `client`"


def test_config_building_errors_are_one_line(tmp_path):
    with pytest.raises(SwarmposeError, match=r"^Zenoh configuration connect/endpoints: Endpoints must be of the "
                                             r"form .*: tcp:1\.2$"):
        zconfig.client_config(["tcp:1.2"])
    config = tmp_path / "deep.json5"
    config.write_text("{mode: " + "[" * 100_000 + "]" * 100_000 + "}")  # zenoh's own parser overflows its stack
    with pytest.raises(SwarmposeError, match=r"deep\.json5: invalid Zenoh configuration: nested deeper than 100"):
        zconfig.router_config([], None, str(config))


def _one_line_error(argv: list[str], command: str, *expected: str) -> str:
    proc = subprocess.run(swarmpose_command() + argv, capture_output=True, text=True, timeout=120)
    lines = proc.stderr.splitlines()
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert len(lines) == 1 and lines[0].startswith(f"swarmpose {command}: error: "), proc.stderr
    assert ".rs:" not in proc.stderr and "Traceback" not in proc.stderr
    for part in expected:
        assert part in lines[0], (part, lines[0])
    return lines[0]


@pytest.mark.processes
def test_router_with_an_unresolvable_listen_endpoint():
    _one_line_error(["router", "--listen", "tcp/999.1.1.1:7447"], "router",
                    "cannot open Zenoh session (listen on tcp/999.1.1.1:7447): failed to lookup address information")


@pytest.mark.processes
def test_router_on_a_busy_port():
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        _one_line_error(["router", "--listen", f"tcp/127.0.0.1:{port}"], "router",
                        f"(listen on tcp/127.0.0.1:{port})", "Address already in use")


@pytest.mark.processes
def test_agent_with_a_malformed_endpoint(ring):
    _one_line_error(["agent", "--scenario", str(ring), "--id", "0", "--connect", "tcp:127.0.0.1"], "agent",
                    "Zenoh configuration connect/endpoints: Endpoints must be of the form", "tcp:127.0.0.1")


@pytest.mark.processes
def test_config_with_a_bad_key(tmp_path: Path, ring: Path) -> None:
    config = tmp_path / "bad.json5"
    config.write_text('// a client\n{\n  mode: "client",\n  scoutin: { multicast: { enabled: false } },\n}\n')
    _one_line_error(["router", "--config", str(config)], "router",
                    f"{config}:4: invalid Zenoh configuration: unknown field `scoutin`")
    _one_line_error(["agent", "--scenario", str(ring), "--id", "0", "--config", str(config)], "agent",
                    f"{config}:4: invalid Zenoh configuration: unknown field `scoutin`")


@pytest.mark.processes
def test_config_nested_too_deep_for_zenoh(tmp_path: Path) -> None:
    config = tmp_path / "deep.json5"
    config.write_text("{mode: " + "[" * 100_000 + "]" * 100_000 + "}")
    _one_line_error(["router", "--config", str(config)], "router", "nested deeper than 100 levels")
