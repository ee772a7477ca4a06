"""``deploy plan``: inventories are validated, and each host gets exactly what it needs.

The plan's files are checked for what matters on a real network: every Zenoh file parses
with Zenoh itself, each router's user dictionary and access-control roles hold only who may
connect to it, secrets are private, commands point at files that exist, and the systemd
units and the commented configurations in ``deploy/`` are what the code generates.
"""

from __future__ import annotations

import json
import re
import stat
from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh

from swarmpose.errors import SwarmposeError
from swarmpose.problem.scenario import save_scenario
from swarmpose.runtime.security import Roles, team_policy
from swarmpose.tools.deployment.inventory import load_inventory
from swarmpose.tools.scenarios import generators
from tests.runtime_helpers import REPO

DEPLOY = REPO / "deploy"
EXAMPLE = DEPLOY / "inventory.example.toml"


@pytest.fixture
def team(tmp_path: Path) -> Path:
    path = tmp_path / "team.json"
    save_scenario(generators.random_geometric(12, seed=3), path)
    return path


@pytest.fixture
def plan(run_cli: Callable[..., tuple[int, str, str]], team: Path, tmp_path: Path) -> Path:
    out = tmp_path / "plan"
    code, stdout, err = run_cli("deploy", "plan", EXAMPLE, "--scenario", team, "--out-dir", out)
    assert code == 0, err
    assert "plan/gamma: router at 192.168.10.3:7447, agents [8, 9, 10, 11]" in stdout
    return out


def _zenoh(path: Path) -> dict:
    """A Zenoh JSON5 file as Zenoh itself reads it (comments, unknown keys rejected)."""
    conf = zenoh.Config.from_file(str(path))
    return {key: json.loads(conf.get_json(key)) for key in ("mode", "listen", "connect", "transport", "access_control")}


def _as_zenoh_reads(access_control: dict) -> dict:
    conf = zenoh.Config()
    conf.insert_json5("access_control", json.dumps(access_control))
    return json.loads(conf.get_json("access_control"))


def test_every_host_gets_its_agents_configs_commands_and_units(plan):
    layout = json.loads((plan / "plan.json").read_text())
    assert [h["name"] for h in layout["hosts"]] == ["alpha", "beta", "gamma"]
    for host in layout["hosts"]:
        d = plan / host["dir"]
        assert sorted(p.name for p in (d / "agents").iterdir()) == sorted(f"agent-{a}.json" for a in host["agents"])
        router, client = _zenoh(d / "router.json5"), _zenoh(d / "client.json5")
        assert router["mode"] == "router" and client["mode"] == "client"
        assert router["listen"]["endpoints"] == ["tls/0.0.0.0:7447"]
        assert client["connect"]["endpoints"] == ["tls/127.0.0.1:7447"]
        # Every file a configuration or command names exists in the host directory.
        for conf in (router, client):
            tls = conf["transport"]["link"]["tls"]
            for key in ("root_ca_certificate", "listen_certificate", "listen_private_key", "connect_certificate",
                        "connect_private_key"):
                if tls[key] is not None:
                    assert (d / tls[key]).is_file(), (host["name"], key)
        for argv in [host["router"], *host["agent_commands"].values()]:
            for flag in ("--config", "--password-file"):
                for k, arg in enumerate(argv):
                    if arg == flag:
                        assert (d / argv[k + 1]).is_file(), (host["name"], argv[k + 1])
        assert (d / "commands.sh").stat().st_mode & stat.S_IXUSR
        units = {p.name: p.read_text() for p in (d / "systemd").iterdir()}
        assert set(units) == {"swarmpose-router.service", "swarmpose-agent@.service"}
        assert "WorkingDirectory=/etc/swarmpose" in units["swarmpose-agent@.service"]
        assert "--config agents/agent-%i.json" in units["swarmpose-agent@.service"]
    # The CA's private key stays in ca/, never in a host directory.
    assert (plan / "ca" / "ca-key.pem").is_file()
    assert not [p for p in plan.rglob("ca-key.pem") if p.parent.name != "ca"]


def test_links_users_and_roles_are_least_privilege(plan):
    routers = {h: _zenoh(plan / h / "router.json5") for h in ("alpha", "beta", "gamma")}
    # Default links: every host connects to the ones listed before it (a full mesh).
    assert routers["alpha"]["connect"]["endpoints"] == []
    assert routers["beta"]["connect"]["endpoints"] == ["tls/192.168.10.1:7447"]
    assert routers["gamma"]["connect"]["endpoints"] == ["tls/192.168.10.1:7447", "tls/192.168.10.2:7447"]

    def users(host: str) -> list[str]:
        return [line.split(":", 1)[0] for line in (plan / host / "secrets" / "users.txt").read_text().splitlines()]

    # A router's dictionary: its own agents, the routers that open links to it, the observer if it comes here.
    assert users("alpha") == ["agent-0", "agent-1", "agent-2", "agent-3", "router-beta", "router-gamma", "observer"]
    assert users("beta") == ["agent-4", "agent-5", "agent-6", "agent-7", "router-gamma"]
    assert users("gamma") == ["agent-8", "agent-9", "agent-10", "agent-11"]
    assert routers["gamma"]["access_control"] == _as_zenoh_reads(team_policy(Roles(
        namespace="field", agents={f"agent-{a}": a for a in range(8, 12)}, observers=[],
        routers=["router-alpha", "router-beta"])))
    # Passwords: one per user, private files, the same on both ends of every link.
    for path in plan.rglob("secrets/*"):
        assert stat.S_IMODE(path.stat().st_mode) == 0o600, path
    dictionary = dict(line.split(":", 1) for line in (plan / "alpha/secrets/users.txt").read_text().splitlines())
    assert (plan / "beta/secrets/router.password").read_text().strip() == dictionary["router-beta"]
    assert (plan / "observer/secrets/observer.password").read_text().strip() == dictionary["observer"]
    assert (plan / "alpha/secrets/agent-2.password").read_text().strip() == dictionary["agent-2"]
    assert len(set(dictionary.values())) == len(dictionary)
    # The README says which port to open, and to whom.
    assert "open TCP port 7447 inbound to beta (192.168.10.2), gamma (192.168.10.3), the observer" in \
        (plan / "alpha" / "README.txt").read_text()


def test_deploy_directory_matches_what_the_code_generates(plan):
    assert (DEPLOY / "swarmpose-router.service").read_text() == \
        (plan / "beta/systemd/swarmpose-router.service").read_text()
    assert (DEPLOY / "swarmpose-agent@.service").read_text() == \
        (plan / "beta/systemd/swarmpose-agent@.service").read_text()
    documented = _zenoh(DEPLOY / "router-tls-acl.json5")
    assert documented["access_control"] == _zenoh(plan / "alpha" / "router.json5")["access_control"]
    assert documented["transport"]["link"]["tls"] == _zenoh(plan / "alpha" / "router.json5")["transport"]["link"]["tls"]
    for path in DEPLOY.glob("*.json5"):
        _zenoh(path)  # every example parses with Zenoh 1.x (unknown keys are errors there)


def test_plain_inventory_gives_tcp_and_no_secrets(run_cli, team, tmp_path):
    inventory = tmp_path / "lab.toml"
    inventory.write_text('[[hosts]]\nname = "one"\naddress = "10.0.0.1"\nagents = [0, 1, 2, 3, 4, 5]\n'
                         '[[hosts]]\nname = "two"\naddress = "lab-two.local"\nagents = [6, 7, 8, 9, 10, 11]\n')
    code, _, err = run_cli("deploy", "plan", inventory, "--scenario", team, "--out-dir", tmp_path / "plan")
    assert code == 0, err
    router = _zenoh(tmp_path / "plan" / "two" / "router.json5")
    assert router["connect"]["endpoints"] == ["tcp/10.0.0.1:7447"]
    assert router["access_control"]["enabled"] is False
    assert not (tmp_path / "plan" / "two" / "secrets").exists() and not (tmp_path / "plan" / "ca").exists()
    assert "--user" not in (tmp_path / "plan" / "two" / "commands.sh").read_text()
    code, _, err = run_cli("deploy", "plan", inventory, "--scenario", team, "--out-dir", tmp_path / "plan")
    assert code == 1 and "exists and is not an empty directory" in err


HOSTS = '[[hosts]]\nname = "a"\naddress = "10.0.0.1"\nagents = [0, 1, 2, 3, 4, 5]\n' \
        '[[hosts]]\nname = "b"\naddress = "10.0.0.2"\nagents = [6, 7, 8, 9, 10, 11]\n'


@pytest.mark.parametrize("text, message", [
    ("hosts = 3", "inv.toml: hosts: expected at least one [[hosts]] table"),
    ('[[hosts]]\nname = "a"\naddress = "10.0.0.1"\nagents = [0, 1, 2, 3, 4, 5]\n',
     "inv.toml: hosts: agents [6, 7, 8, 9, 10, 11] of the scenario are on no host"),
    (HOSTS.replace("[6, 7", "[5, 6, 7"), "inv.toml: hosts[1].agents: agent 5 is also on host 'a'"),
    (HOSTS.replace("11]", "11, 12]"), "inv.toml: hosts[1].agents: agent 12 is not in the scenario (ids 0..11)"),
    (HOSTS + 'links = ["c"]\n', "inv.toml: hosts[1].links: 'c' is not another host of the inventory"),
    (HOSTS.replace('"10.0.0.2"', '"not an address!"'), "inv.toml: hosts[1].address: 'not an address!' is neither"),
    (HOSTS.replace('name = "b"', 'name = "a"'), "inv.toml: hosts[1].name: host 'a' is listed twice"),
    (HOSTS.replace('name = "b"', 'name = "observer"'), "inv.toml: hosts[1].name: 'observer' is reserved"),
    ("[security]\nacl = true\n" + HOSTS, "inv.toml: security.acl: access control identifies agents by user name"),
    ("[security]\ntls = true\nauth = true\nacl = true\n" + HOSTS, "inv.toml: security.acl: with several routers"),
    ("[security]\nmtls = true\n" + HOSTS, "inv.toml: security.mtls: mutual TLS needs tls = true"),
    ("[security]\ntls = 1\n" + HOSTS, "inv.toml: security.tls: expected true or false"),
    ("colour = 3\n" + HOSTS, "inv.toml: document: unknown key(s) ['colour']"),
    ("[agent]\nmode = \"fast\"\n" + HOSTS, "inv.toml: agent.mode: 'fast' is not one of"),
    ("port = 99999\n" + HOSTS, "inv.toml: port: expected an integer in [1, 65535]"),
    ('[observer]\nrouter = "z"\n' + HOSTS, "inv.toml: observer.router: 'z' is not a host of the inventory"),
    ("[[hosts]\n", "inv.toml: not valid TOML"),
])
def test_bad_inventories_name_the_file_and_field(tmp_path, text, message):
    path = tmp_path / "inv.toml"
    path.write_text(text)
    with pytest.raises(SwarmposeError, match=re.escape(message)):
        load_inventory(path, list(range(12)))


def test_missing_inventory_is_one_line(run_cli, team, tmp_path):
    code, _, err = run_cli("deploy", "plan", tmp_path / "nope.toml", "--scenario", team, "--out-dir", tmp_path / "p")
    assert code == 1 and err.strip().endswith("nope.toml: no such inventory file") and len(err.splitlines()) == 1
