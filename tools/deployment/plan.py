"""``swarmpose deploy plan``: from an inventory and a scenario, everything each machine needs.

``write_plan`` writes, under ``OUT``::

    plan.json                 # machine-readable: per host the exact command lines (argv)
    ca/                       # with TLS: the development CA and every certificate (keep ca-key.pem offline)
    <host>/                   # copy to <install_dir> on that machine; paths inside are relative to it
      README.txt              # how to install it, which port to open and to whom
      router.json5            # the router's Zenoh configuration (listen, links, TLS, users, access control)
      client.json5            # the Zenoh configuration of the agents on this host (their local router)
      agents/agent-<id>.json  # per-agent files (swarmpose-agent/1)
      secrets/                # passwords (mode 0600) and the router's user dictionary
      tls/                    # the CA certificate, this router's certificate and key, the clients'
      commands.sh             # start the router and the agents by hand
      systemd/swarmpose-router.service, systemd/swarmpose-agent@.service
    observer/                 # if the inventory names an observer: its configuration and command

Every router listens on ``<proto>/0.0.0.0:<port>`` and opens a link to each router of its
``links``; agents connect to their own machine's router over loopback, so only router
ports are ever reached from the network.  User names are ``agent-<id>``,
``router-<host>`` and ``observer``; certificate common names ``router-<host>`` (the ACL
identifies linked routers by them), ``clients-<host>`` and ``observer``.  Each router's
user dictionary and access-control roles hold only who may connect to it.
"""

from __future__ import annotations

import json
import secrets
import shlex
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarmpose.errors import SwarmposeError
from swarmpose.files import write_atomically
from swarmpose.problem.scenario import Scenario
from swarmpose.runtime.security import Roles, team_policy
from swarmpose.tools.deployment.inventory import Host, Inventory
from swarmpose.tools.scenarios.split import split_scenario

if TYPE_CHECKING:
    from swarmpose.tools.deployment.certs import Pki

PLAN_FORMAT = "swarmpose-plan/1"


def router_user(host: str) -> str:
    return f"router-{host}"


def agent_user(agent: int) -> str:
    return f"agent-{agent}"


OBSERVER = "observer"


def _proto(inv: Inventory) -> str:
    return "tls" if inv.security.tls else "tcp"


def _endpoint(inv: Inventory, address: str) -> str:
    host = f"[{address}]" if ":" in address else address
    return f"{_proto(inv)}/{host}:{inv.port}"


ANY_ADDRESS = ("0.0.0.0", "::")


def _local_address(host: Host) -> str:
    """Where the agents of ``host`` reach its router: loopback, unless it binds one address only."""
    return "127.0.0.1" if host.listen in ANY_ADDRESS else host.listen


def _names(host: Host) -> list[str]:
    """The names and addresses a router is dialled at: its certificate's subject alternative names."""
    return [host.address, *([] if host.listen in ANY_ADDRESS else [host.listen])]


def _linked_from(inv: Inventory, host: Host) -> list[Host]:
    """Hosts whose routers open a link to ``host``'s router."""
    return [h for h in inv.hosts if host.name in h.links]


def _dumps(value: Any, depth: int = 0) -> str:
    """JSON indented by structure, with lists of plain values kept on one line (readable ACLs)."""
    pad, end = "  " * (depth + 1), "  " * depth
    if isinstance(value, dict) and value:
        items = ",\n".join(f"{pad}{json.dumps(k)}: {_dumps(v, depth + 1)}" for k, v in value.items())
        return "{\n" + items + f"\n{end}}}"
    if isinstance(value, list) and any(isinstance(v, (dict, list)) for v in value):
        return "[\n" + ",\n".join(f"{pad}{_dumps(v, depth + 1)}" for v in value) + f"\n{end}]"
    return json.dumps(value)


def _write_json5(path: Path, comment: list[str], doc: dict[str, Any]) -> None:
    header = "".join(f"// {line}\n" for line in comment)
    write_atomically(path, header + _dumps(doc) + "\n")


def _write_secret(path: Path, text: str) -> None:
    write_atomically(path, text, mode=0o600)


def _tls_section(inv: Inventory, cert: str | None, listen: bool) -> dict[str, Any]:
    """``transport/link/tls`` with paths relative to the host directory."""
    tls: dict[str, Any] = {"root_ca_certificate": "tls/ca.pem"}
    if cert is not None:
        if listen:
            tls["listen_certificate"] = f"tls/{cert}.pem"
            tls["listen_private_key"] = f"tls/{cert}-key.pem"
        if inv.security.mtls:
            tls["connect_certificate"] = f"tls/{cert}.pem"
            tls["connect_private_key"] = f"tls/{cert}-key.pem"
    if inv.security.mtls:
        tls["enable_mtls"] = True
    return tls


def _common(doc: dict[str, Any]) -> dict[str, Any]:
    """What every swarmpose process sets anyway, so the files also work with a plain ``zenohd``."""
    doc["scouting"] = {"multicast": {"enabled": False}, "delay": 0}
    return doc


def _router_doc(inv: Inventory, host: Host) -> dict[str, Any]:
    doc: dict[str, Any] = {"mode": "router", "listen": {"endpoints": [_endpoint(inv, host.listen)]},
                           "connect": {"endpoints": [_endpoint(inv, inv.host(n).address) for n in host.links]}}
    transport: dict[str, Any] = {}
    if inv.security.tls:
        transport["link"] = {"tls": _tls_section(inv, router_user(host.name), listen=True)}
    if inv.security.auth:
        transport["auth"] = {"usrpwd": {"dictionary_file": "secrets/users.txt"}}
    if transport:
        doc["transport"] = transport
    if inv.security.acl:
        doc["access_control"] = team_policy(_roles(inv, host))
    return _common(doc)


def _roles(inv: Inventory, host: Host) -> Roles:
    links = {*host.links, *(h.name for h in _linked_from(inv, host))}
    return Roles(namespace=inv.namespace, agents={agent_user(a): a for a in host.agents},
                 observers=[OBSERVER] if inv.observer_router == host.name else [],
                 routers=[router_user(n) for n in sorted(links)])


def _client_doc(inv: Inventory, endpoint: str, cert: str) -> dict[str, Any]:
    doc: dict[str, Any] = {"mode": "client", "connect": {"endpoints": [endpoint]}}
    if inv.security.tls:
        doc["transport"] = {"link": {"tls": _tls_section(inv, cert if inv.security.mtls else None, listen=False)}}
    return _common(doc)


def _auth_args(inv: Inventory, user: str, password_file: str) -> list[str]:
    return ["--user", user, "--password-file", password_file] if inv.security.auth else []


def router_argv(inv: Inventory, host: Host) -> list[str]:
    argv = [inv.swarmpose, "router", "--config", "router.json5"]
    if host.links:
        argv += _auth_args(inv, router_user(host.name), "secrets/router.password")
    return argv


def agent_argv(inv: Inventory, agent: int | str) -> list[str]:
    """The agent's command line; ``agent`` may be ``"%i"`` (the systemd template's instance)."""
    estimator = (["--mode", inv.mode] if inv.estimator == "consensus" else
                 ["--estimator", inv.estimator, "--gn-method", inv.gn_method])
    return [inv.swarmpose, "agent", "--config", f"agents/agent-{agent}.json", "--config", "client.json5",
            "--namespace", inv.namespace, *estimator, "--rate", f"{inv.rate:g}",
            *_auth_args(inv, f"agent-{agent}", f"secrets/agent-{agent}.password")]


def observer_argv(inv: Inventory, agents: int) -> list[str]:
    return [inv.swarmpose, "observe", "--config", "observer.json5", "--namespace", inv.namespace,
            "--expect", str(agents), "--dashboard", *_auth_args(inv, OBSERVER, "secrets/observer.password")]


def _unit(description: str, inv: Inventory, argv: list[str], after: list[str]) -> str:
    wants = " ".join(["network-online.target", *after])
    return (
        "# Written by `swarmpose deploy plan`; install: copy to /etc/systemd/system/, then\n"
        "# `systemctl daemon-reload`.  The service user must own the install directory:\n"
        f"#   useradd --system swarmpose && chown -R swarmpose: {inv.install_dir}\n"
        "[Unit]\n"
        f"Description={description}\n"
        f"After={wants}\n"
        f"Wants={wants}\n"
        "\n"
        "[Service]\n"
        "User=swarmpose\n"
        "Group=swarmpose\n"
        f"WorkingDirectory={inv.install_dir}\n"
        f"ExecStart={shlex.join(argv)}\n"
        "Restart=on-failure\n"
        "RestartSec=2\n"
        "NoNewPrivileges=yes\n"
        "ProtectSystem=strict\n"
        "ProtectHome=yes\n"
        "PrivateTmp=yes\n"
        "\n"
        "[Install]\n"
        "WantedBy=multi-user.target\n"
    )


def _write_commands(directory: Path, what: str, background: list[list[str]],
                    foreground: list[str] | None = None) -> None:
    """``commands.sh`` (executable) in ``directory``: starts ``background`` (a pause after each),
    then ``foreground``."""
    body = "".join(f"{shlex.join(argv)} &\nsleep 2\n" for argv in background)
    body += f"{shlex.join(foreground)}\n" if foreground else "wait\n"
    script = directory / "commands.sh"
    write_atomically(
        script,
        "#!/bin/sh\n"
        f"# {what} (written by `swarmpose deploy plan`): one long-running process per line.\n"
        "# Paths are relative to this directory; Ctrl-C stops everything this script started.\n"
        "set -eu\n"
        'cd "$(dirname "$0")"\n'
        "trap 'trap - INT TERM EXIT; kill 0' INT TERM EXIT\n"
        f"{body}",
        mode=0o755,
    )


def _readme(inv: Inventory, host: Host, inbound: list[str]) -> str:
    units = " ".join(["swarmpose-router", *(f"swarmpose-agent@{a}" for a in host.agents)])
    firewall = (f"open TCP port {inv.port} inbound to {', '.join(inbound)}." if inbound else
                f"no inbound port: this router only opens links (to {', '.join(host.links)}).")
    return (
        f"Host {host.name} ({host.address}) of namespace {inv.namespace!r}: a router and agents {host.agents}.\n\n"
        f"Install (as root on {host.name}):\n"
        f"  copy this directory to {inv.install_dir} "
        f"(e.g. rsync -a {host.name}/ root@{host.address}:{inv.install_dir}/)\n"
        f"  useradd --system swarmpose; chown -R swarmpose: {inv.install_dir}\n"
        f"  cp {inv.install_dir}/systemd/*.service /etc/systemd/system/ && systemctl daemon-reload\n"
        f"  systemctl enable --now {units}\n"
        f"or, by hand: sh {inv.install_dir}/commands.sh\n\n"
        f"Firewall: {firewall}\n"
        "The agents talk to this machine's router over loopback and need no open port.\n"
    )


def _copy_tls(pki: Pki, names: list[str], directory: Path) -> None:
    tls = directory / "tls"
    tls.mkdir()
    shutil.copy2(pki.ca.cert, tls / "ca.pem")
    for name in names:
        issued = pki.routers.get(name) or pki.clients[name]
        shutil.copy2(issued.cert, tls / f"{name}.pem")
        shutil.copy2(issued.key, tls / f"{name}-key.pem")


def _secrets(directory: Path, passwords: dict[str, str], own: dict[str, str], dictionary: list[str] | None) -> None:
    """Password files ``own`` (file name → user) and, for a router, its dictionary of ``dictionary`` users."""
    sec = directory / "secrets"
    sec.mkdir(mode=0o700)
    for file_name, user in own.items():
        _write_secret(sec / file_name, passwords[user] + "\n")
    if dictionary is not None:
        _write_secret(sec / "users.txt", "".join(f"{u}:{passwords[u]}\n" for u in dictionary))


def _write_host(inv: Inventory, scenario: Scenario, host: Host, d: Path, pki: Pki | None,
                passwords: dict[str, str]) -> dict[str, Any]:
    """Everything host ``host`` needs, in ``d``; returns its ``plan.json`` entry."""
    d.mkdir()
    split_scenario(scenario, d / "agents", host.agents)
    _write_json5(d / "router.json5", [f"Router of host {host.name}: written by `swarmpose deploy plan` from "
                                      f"{Path(inv.path).name}.",
                                      f"Relative paths are relative to the install directory ({inv.install_dir})."],
                 _router_doc(inv, host))
    _write_json5(d / "client.json5", [f"Agents of host {host.name}: clients of this machine's router."],
                 _client_doc(inv, _endpoint(inv, _local_address(host)), f"clients-{host.name}"))
    if pki is not None:
        _copy_tls(pki, [router_user(host.name), *([f"clients-{host.name}"] if inv.security.mtls else [])], d)
    if inv.security.auth:
        own = {f"agent-{a}.password": agent_user(a) for a in host.agents}
        if host.links:
            own["router.password"] = router_user(host.name)
        dictionary = [*(agent_user(a) for a in host.agents),
                      *(router_user(h.name) for h in _linked_from(inv, host)),
                      *([OBSERVER] if inv.observer_router == host.name else [])]
        _secrets(d, passwords, own, dictionary)
    router = router_argv(inv, host)
    agents = {str(a): agent_argv(inv, a) for a in host.agents}
    _write_commands(d, f"Host {host.name}", [router, *agents.values()])
    systemd = d / "systemd"
    systemd.mkdir()
    write_atomically(systemd / "swarmpose-router.service",
                     _unit(f"swarmpose Zenoh router (host {host.name})", inv, router, []))
    write_atomically(systemd / "swarmpose-agent@.service",
                     _unit(f"swarmpose agent %i (host {host.name})", inv, agent_argv(inv, "%i"),
                           ["swarmpose-router.service"]))
    inbound = [f"{h.name} ({h.address})" for h in _linked_from(inv, host)]
    if inv.observer_router == host.name:
        inbound.append("the observer")
    write_atomically(d / "README.txt", _readme(inv, host, inbound))
    return {"name": host.name, "address": host.address, "dir": d.name, "agents": host.agents, "links": host.links,
            "router": router, "agent_commands": agents}


def _write_observer(inv: Inventory, scenario: Scenario, d: Path, pki: Pki | None,
                    passwords: dict[str, str]) -> dict[str, Any]:
    """The observer's configuration, credentials and command, in ``d``; returns its ``plan.json`` entry."""
    d.mkdir()
    router_host = inv.host(inv.observer_router or "")
    _write_json5(d / "observer.json5", [f"The observer: a client of host {router_host.name}'s router."],
                 _client_doc(inv, _endpoint(inv, router_host.address), OBSERVER))
    if pki is not None:
        _copy_tls(pki, [OBSERVER] if inv.security.mtls else [], d)
    if inv.security.auth:
        _secrets(d, passwords, {"observer.password": OBSERVER}, None)
    argv = observer_argv(inv, len(scenario.agents()))
    _write_commands(d, "The observer", [], argv)
    return {"dir": d.name, "router": router_host.name, "command": argv}


def write_plan(inv: Inventory, scenario: Scenario, out: str | Path) -> dict[str, Any]:
    """Write the whole plan (see the module doc); returns the ``plan.json`` document."""
    root = Path(out)
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise SwarmposeError(f"{out}: exists and is not an empty directory (a plan holds secrets; "
                             f"write it to a new directory)")
    root.mkdir(parents=True, exist_ok=True)
    pki = None
    if inv.security.tls:
        clients = [f"clients-{h.name}" for h in inv.hosts] if inv.security.mtls else []
        if inv.security.mtls and inv.observer_router is not None:
            clients.append(OBSERVER)
        from swarmpose.tools.deployment.certs import make_pki  # cryptography: only for a plan with TLS

        pki = make_pki(root / "ca", {router_user(h.name): _names(h) for h in inv.hosts}, clients)
    users = [*(agent_user(a) for a in scenario.agents()), *(router_user(h.name) for h in inv.hosts), OBSERVER]
    passwords = {u: secrets.token_urlsafe(24) for u in users} if inv.security.auth else {}
    plan: dict[str, Any] = {
        "format": PLAN_FORMAT, "namespace": inv.namespace, "port": inv.port, "security": inv.security.__dict__,
        "hosts": [_write_host(inv, scenario, host, root / host.name, pki, passwords) for host in inv.hosts],
        "observer": (_write_observer(inv, scenario, root / "observer", pki, passwords)
                     if inv.observer_router is not None else None),
    }
    write_atomically(root / "plan.json", json.dumps(plan, indent=2) + "\n")
    return plan
