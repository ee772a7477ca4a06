"""``deploy certs`` and the security flags: real certificates, one-line errors, no password shown."""

from __future__ import annotations

import ipaddress
import json
import stat
from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from swarmpose.errors import SwarmposeError
from swarmpose.runtime import zconfig
from swarmpose.runtime.security import Security, load_roles
from tests.runtime_helpers import REPO


def _cert(path: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def test_certs_form_a_verifiable_chain_with_the_requested_names(run_cli, tmp_path):
    code, out, err = run_cli("deploy", "certs", "--out-dir", tmp_path, "--router", "edge=edge.example.org,192.168.10.1",
                             "--client", "robot-7", "--days", "30")
    assert code == 0, err
    assert "keep it off the robots" in out
    ca = _cert(tmp_path / "ca.pem")
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    router, client = _cert(tmp_path / "edge.pem"), _cert(tmp_path / "robot-7.pem")
    for leaf in (router, client):
        leaf.verify_directly_issued_by(ca)
        assert not leaf.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
        assert (leaf.not_valid_after_utc - leaf.not_valid_before_utc).days == 30
    san = router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert san.get_values_for_type(x509.DNSName) == ["edge.example.org", "localhost"]
    assert san.get_values_for_type(x509.IPAddress) == [ipaddress.ip_address("192.168.10.1"),
                                                       ipaddress.ip_address("127.0.0.1")]
    eku = router.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
    assert list(eku) == [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
    assert list(client.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value) == \
        [ExtendedKeyUsageOID.CLIENT_AUTH]
    assert client.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == "robot-7"
    for key in tmp_path.glob("*-key.pem"):
        assert stat.S_IMODE(key.stat().st_mode) == 0o600


@pytest.mark.parametrize("args, message", [
    (["--router", "=a,b"], "--router '=a,b': expected NAME or NAME=HOST,IP,..."),
    (["--router", "r=bad name"], "'bad name' is neither a host name nor an IP address"),
    (["--client", "ca"], "certificate names must be distinct and not 'ca'"),
    (["--client", "a/b"], "certificate name 'a/b' must be letters"),
])
def test_bad_certificate_requests_are_one_line(run_cli, tmp_path, args, message):
    code, _, err = run_cli("deploy", "certs", "--out-dir", tmp_path, *args)
    assert code == 1 and message in err and len(err.strip().splitlines()) == 1


@pytest.fixture
def scenario_args(scenario_file: Callable[..., Path]) -> list[str]:
    return ["--scenario", str(scenario_file("paper-ring", agents=5, seed=1)), "--id", "0",
            "--connect", "tls/127.0.0.1:1"]


def test_security_flags_are_checked_before_anything_connects(run_cli, scenario_args, tmp_path):
    empty = tmp_path / "empty.password"
    empty.write_text("\n")
    cases = [
        (["--tls-ca", str(tmp_path / "missing-ca.pem")], f"--tls-ca {tmp_path / 'missing-ca.pem'}: no such file"),
        (["--tls-cert", str(empty)], "--tls-cert and --tls-key go together"),
        (["--user", "agent-0"], "--user and --password-file go together"),
        (["--user", "agent-0", "--password-file", str(tmp_path / "nope")], "--password-file"),
        (["--user", "agent-0", "--password-file", str(empty)], "the first line (the password) is empty"),
        (["--user", "a:b", "--password-file", str(empty)], "user name 'a:b' must be non-empty, without ':'"),
    ]
    for flags, message in cases:
        code, _, err = run_cli("agent", *scenario_args, *flags)
        assert code == 1 and message in err and len(err.strip().splitlines()) == 1, (flags, err)


def test_files_named_inside_a_zenoh_configuration_are_checked(tmp_path):
    conf = tmp_path / "client.json5"
    conf.write_text('{ transport: { link: { tls: { root_ca_certificate: "nowhere/ca.pem" } } } }')
    with pytest.raises(SwarmposeError, match="client.json5: transport/link/tls/root_ca_certificate: "
                                             "nowhere/ca.pem: no such file"):
        zconfig.client_config(["tls/127.0.0.1:1"], str(conf))


def test_acl_that_would_deny_everything_is_refused(tmp_path):
    roles = tmp_path / "roles.json"
    roles.write_text(json.dumps({"format": "swarmpose-acl/1", "namespace": "lab", "agents": {"agent-0": 0}}))
    with pytest.raises(SwarmposeError, match="access control identifies clients by user name: it needs a user dict"):
        zconfig.router_config(["tcp/127.0.0.1:1"], security=Security(roles=load_roles(str(roles))))
    users = tmp_path / "users.txt"
    users.write_text("agent-0:pw\n")
    with pytest.raises(SwarmposeError, match="access control with links to other routers .* needs mutual TLS"):
        zconfig.router_config(["tcp/127.0.0.1:1"], ["tcp/127.0.0.1:2"],
                              security=Security(users_file=str(users), roles=load_roles(str(roles))))
    roles.write_text(json.dumps({"format": "swarmpose-acl/1", "namespace": "lab", "routers": ["router-b"]}))
    with pytest.raises(SwarmposeError, match="access control by certificate common name needs mutual TLS"):
        zconfig.router_config(["tls/127.0.0.1:1"],
                              security=Security(users_file=str(users), roles=load_roles(str(roles))))
    roles.write_text(json.dumps({"format": "swarmpose-acl/1", "agents": {"agent-0": "zero"}}))
    with pytest.raises(SwarmposeError, match="roles.json: agents: expected an object mapping user names to agent ids"):
        load_roles(str(roles))


def test_the_acl_flag_gives_the_documented_policy(tmp_path):
    roles = tmp_path / "roles.json"
    roles.write_text(json.dumps({"format": "swarmpose-acl/1", "namespace": "field",
                                 "agents": {f"agent-{a}": a for a in range(4)}, "observers": ["observer"],
                                 "routers": ["router-beta", "router-gamma"]}))
    users = tmp_path / "users.txt"
    users.write_text("agent-0:pw\n")
    conf = zconfig.router_config(["tcp/127.0.0.1:1"], security=Security(mtls=True, users_file=str(users),
                                                                          roles=load_roles(str(roles))))
    documented = zenoh.Config.from_file(str(REPO / "deploy" / "router-tls-acl.json5"))
    assert json.loads(conf.get_json("access_control")) == json.loads(documented.get_json("access_control"))


def test_passwords_are_never_shown(tmp_path):
    secret = "correct-horse-battery-staple"
    security = Security(user="agent-0", password=secret)
    assert secret not in repr(security)
    conf = zconfig.client_config(["tcp/127.0.0.1:1"], connect_timeout_ms=200, security=security)
    assert json.loads(conf.get_json("transport/auth/usrpwd/password")) == secret  # reaches Zenoh, in memory only
    with pytest.raises(SwarmposeError) as failure:
        zconfig.open_session(conf, "agent 0")
    assert secret not in str(failure.value)
