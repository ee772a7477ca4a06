"""Deployment inventories (TOML): which hosts there are, how they are reached, which agents run where.

Format (``deploy/inventory.example.toml`` is a commented example)::

    namespace = "field"              # key-space namespace (default "default")
    port = 7447                      # every router's port (default 7447)
    install_dir = "/etc/swarmpose"   # where each host's plan directory is installed
    swarmpose = "/usr/local/bin/swarmpose"   # the command on the hosts (systemd needs a full path)

    [security]                       # all default to false: plain TCP for a lab network
    tls = true                       # tls/ endpoints; the plan makes a development CA and certificates
    mtls = true                      # clients and linked routers present certificates too
    auth = true                      # user/password of every client and router at the routers
    acl = true                       # swarmpose's standard access-control policy at every router

    [agent]                          # options of every agent process
    estimator = "consensus"          # or "gauss-newton" (then gn_method = "block" | "two-level")
    mode = "pose"                    # consensus: translation | rotation | pose
    rate = 100.0

    [[hosts]]                        # one table per machine; each runs a router
    name = "alpha"
    address = "192.168.10.1"         # how the other machines reach it (IP or DNS name)
    listen = "0.0.0.0"               # the address its router binds (default: every interface)
    agents = [0, 1, 2, 3]
    links = []                       # routers it connects to (default: every host listed before it)

    [observer]                       # optional
    router = "alpha"                 # the host whose router the observer connects to

Validation names the file and the field; every agent of the scenario must be on exactly one host.
"""

from __future__ import annotations

import ipaddress
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarmpose.consensus.options import MODES
from swarmpose.errors import SwarmposeError, shown
from swarmpose.families import FAMILIES
from swarmpose.gauss_newton.options import METHODS

# Directory names of a plan beside the hosts' (swarmpose.tools.deployment.plan).
RESERVED = ("ca", "observer")


@dataclass(frozen=True)
class Host:
    """One machine: its router's address and the agents it runs."""

    name: str
    address: str
    listen: str
    agents: list[int]
    links: list[str]


@dataclass(frozen=True)
class SecuritySpec:
    """Which protections the deployment uses."""

    tls: bool = False
    mtls: bool = False
    auth: bool = False
    acl: bool = False


@dataclass(frozen=True)
class Inventory:
    """A validated inventory."""

    path: str
    namespace: str
    port: int
    install_dir: str
    swarmpose: str
    security: SecuritySpec
    mode: str
    rate: float
    hosts: list[Host]
    observer_router: str | None
    estimator: str = "consensus"
    gn_method: str = "block"

    def host(self, name: str) -> Host:
        return next(h for h in self.hosts if h.name == name)


class _Doc:
    """Typed access to the parsed TOML, raising one-line errors that name the file and field."""

    def __init__(self, path: str) -> None:
        self.path = path

    def fail(self, where: str, what: str) -> SwarmposeError:
        return SwarmposeError(f"{self.path}: {where}: {what}")

    def table(self, value: Any, where: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(where, "expected a table")
        return value

    def known(self, table: dict[str, Any], where: str, keys: set[str]) -> None:
        unknown = sorted(set(table) - keys)
        if unknown:
            raise self.fail(where, f"unknown key(s) {unknown}; expected some of {sorted(keys)}")

    def string(self, value: Any, where: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(where, "expected a non-empty string")
        return value

    def name(self, value: Any, where: str) -> str:
        text = self.string(value, where)
        if not all(c.isalnum() or c in "-_" for c in text):
            raise self.fail(where, f"{text!r} must be letters, digits, '-' or '_'")
        return text

    def boolean(self, value: Any, where: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(where, "expected true or false")
        return value

    def integer(self, value: Any, where: str, low: int, high: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise self.fail(where, f"expected an integer in [{low}, {high}], got {shown(value)}")
        return value


def _address(doc: _Doc, value: Any, where: str) -> str:
    text = doc.string(value, where)
    try:
        ipaddress.ip_address(text)
        return text
    except ValueError:
        pass
    labels = text.split(".")
    if not all(label and all(c.isalnum() or c == "-" for c in label) for label in labels):
        raise doc.fail(where, f"{text!r} is neither an IP address nor a host name")
    return text


def _read(path: str) -> dict[str, Any]:
    try:
        return tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise SwarmposeError(f"{path}: no such inventory file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SwarmposeError(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise SwarmposeError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise SwarmposeError(f"{path}: not valid TOML: nested too deeply") from None
    except ValueError:  # not a syntax error: tomllib's int() of more digits than Python converts
        raise SwarmposeError(f"{path}: not valid TOML: a number has more digits than can be converted") from None


def _security(doc: _Doc, raw: dict[str, Any]) -> SecuritySpec:
    sec = doc.table(raw.get("security", {}), "security")
    doc.known(sec, "security", {"tls", "mtls", "auth", "acl"})
    return SecuritySpec(**{k: doc.boolean(v, f"security.{k}") for k, v in sec.items()})


def _agent(doc: _Doc, raw: dict[str, Any]) -> tuple[str, str, str, float]:
    """``[agent]``: (estimator, consensus mode, gauss-newton method, rate)."""
    agent = doc.table(raw.get("agent", {}), "agent")
    doc.known(agent, "agent", {"estimator", "mode", "gn_method", "rate"})
    estimator = doc.string(agent.get("estimator", "consensus"), "agent.estimator")
    if estimator not in FAMILIES:
        raise doc.fail("agent.estimator", f"{estimator!r} is not one of {list(FAMILIES)}")
    mode = doc.string(agent.get("mode", "pose"), "agent.mode")
    if mode not in MODES:
        raise doc.fail("agent.mode", f"{mode!r} is not one of {list(MODES)}")
    method = doc.string(agent.get("gn_method", "block"), "agent.gn_method")
    if method not in METHODS:
        raise doc.fail("agent.gn_method", f"{method!r} is not one of {list(METHODS)}")
    rate = agent.get("rate", 100.0)
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not 0 <= rate <= sys.float_info.max:
        raise doc.fail("agent.rate", f"expected a number ≥ 0 (Hz; 0 = as fast as possible), got {shown(rate)}")
    return estimator, mode, method, float(rate)


def _host(doc: _Doc, entry: Any, where: str, hosts: list[Host], where_is: dict[int, str], wanted: set[int]) -> Host:
    """One ``[[hosts]]`` table; ``where_is`` learns where its agents run."""
    entry = doc.table(entry, where)
    doc.known(entry, where, {"name", "address", "listen", "agents", "links"})
    name = doc.name(entry.get("name"), f"{where}.name")
    if name in RESERVED:
        raise doc.fail(f"{where}.name", f"{name!r} is reserved for a directory of the plan")
    if any(h.name == name for h in hosts):
        raise doc.fail(f"{where}.name", f"host {name!r} is listed twice")
    address = _address(doc, entry.get("address"), f"{where}.address")
    listen = doc.string(entry.get("listen", "0.0.0.0"), f"{where}.listen")
    try:
        ipaddress.ip_address(listen)
    except ValueError:
        raise doc.fail(f"{where}.listen", f"{listen!r} is not an IP address") from None
    agents = entry.get("agents", [])
    if not isinstance(agents, list):
        raise doc.fail(f"{where}.agents", "expected a list of agent ids")
    for a in agents:
        doc.integer(a, f"{where}.agents", 0, 1 << 31)
        if a not in wanted:
            raise doc.fail(f"{where}.agents", f"agent {a} is not in the scenario (ids {min(wanted)}..{max(wanted)})")
        if a in where_is:
            raise doc.fail(f"{where}.agents", f"agent {a} is also on host {where_is[a]!r}")
        where_is[a] = name
    links = entry.get("links")
    if links is None:
        links = [h.name for h in hosts]
    elif not isinstance(links, list) or not all(isinstance(link, str) for link in links):
        raise doc.fail(f"{where}.links", "expected a list of host names")
    return Host(name=name, address=address, listen=listen, agents=sorted(agents), links=list(links))


def _hosts(doc: _Doc, raw: dict[str, Any], wanted: set[int]) -> list[Host]:
    """Every ``[[hosts]]`` table: names unique, links to other hosts, every agent on exactly one."""
    entries = raw.get("hosts")
    if not isinstance(entries, list) or not entries:
        raise doc.fail("hosts", "expected at least one [[hosts]] table")
    hosts: list[Host] = []
    where_is: dict[int, str] = {}
    for k, entry in enumerate(entries):
        hosts.append(_host(doc, entry, f"hosts[{k}]", hosts, where_is, wanted))
    names = {h.name for h in hosts}
    for k, h in enumerate(hosts):
        for link in h.links:
            if link not in names or link == h.name:
                raise doc.fail(f"hosts[{k}].links", f"{link!r} is not another host of the inventory")
    missing = sorted(wanted - where_is.keys())
    if missing:
        raise doc.fail("hosts", f"agents {missing} of the scenario are on no host")
    return hosts


def _check_security(doc: _Doc, security: SecuritySpec, hosts: list[Host]) -> None:
    if security.mtls and not security.tls:
        raise doc.fail("security.mtls", "mutual TLS needs tls = true")
    if security.acl and not security.auth:
        raise doc.fail("security.acl", "access control identifies agents by user name: it needs auth = true")
    if security.acl and len(hosts) > 1 and not security.mtls:
        raise doc.fail("security.acl", "with several routers, access control needs mtls = true "
                                       "(linked routers identify each other by certificate)")


def load_inventory(path: str | Path, scenario_agents: list[int]) -> Inventory:
    """Read and validate ``path`` against the scenario's agent ids."""
    path = str(path)
    raw = _read(path)
    doc = _Doc(path)
    doc.known(raw, "document", {"namespace", "port", "install_dir", "swarmpose", "security", "agent", "hosts",
                                "observer"})
    namespace = doc.name(raw.get("namespace", "default"), "namespace")
    port = doc.integer(raw.get("port", 7447), "port", 1, 65535)
    install_dir = doc.string(raw.get("install_dir", "/etc/swarmpose"), "install_dir")
    if not install_dir.startswith("/"):
        raise doc.fail("install_dir", f"{install_dir!r} must be an absolute path (systemd's WorkingDirectory)")
    swarmpose = doc.string(raw.get("swarmpose", "/usr/local/bin/swarmpose"), "swarmpose")
    security = _security(doc, raw)
    estimator, mode, method, rate = _agent(doc, raw)
    hosts = _hosts(doc, raw, set(scenario_agents))
    observer = doc.table(raw.get("observer", {}), "observer")
    doc.known(observer, "observer", {"router"})
    observer_router = observer.get("router")
    if observer_router is not None and (not isinstance(observer_router, str)
                                        or observer_router not in {h.name for h in hosts}):
        raise doc.fail("observer.router", f"{shown(observer_router)} is not a host of the inventory")
    _check_security(doc, security, hosts)
    return Inventory(path=path, namespace=namespace, port=port, install_dir=install_dir.rstrip("/") or "/",
                     swarmpose=swarmpose, security=security, mode=mode, rate=rate, hosts=hosts,
                     observer_router=observer_router, estimator=estimator, gn_method=method)
