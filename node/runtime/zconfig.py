"""Zenoh session configurations for swarmpose processes.

Every process gets an explicit configuration: multicast scouting off (it may not work on
the host, and it makes ``open()`` wait), explicit endpoints, a short link lease so a frozen
peer is noticed in about a second, and an optional user JSON5 file applied first (its
values are then overridden only by the explicit flags).  Transport security (TLS files,
user/password, the router's user dictionary and access control) comes from a
:class:`swarmpose.runtime.security.Security`; the Zenoh 1.x keys it sets are listed in
docs/deployment.md.  Every file a configuration names — by flag or in the JSON5 file — is
checked before Zenoh sees it, so a typo is a one-line error, not a connect timeout.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import zenoh

from swarmpose.errors import SwarmposeError
from swarmpose.runtime.security import Security, team_policy

DEFAULT_LEASE_MS = 1000
DEFAULT_CONNECT_TIMEOUT_MS = 10000

TLS = "transport/link/tls"
USRPWD = "transport/auth/usrpwd"
# Keys whose value is a file Zenoh reads when the session opens.
FILE_KEYS = (f"{TLS}/root_ca_certificate", f"{TLS}/listen_certificate", f"{TLS}/listen_private_key",
             f"{TLS}/connect_certificate", f"{TLS}/connect_private_key", f"{USRPWD}/dictionary_file")


def namespace_prefix(namespace: str) -> str:
    """``swarmpose/<ns>``; the namespace must be a single key-expression chunk."""
    if not namespace or any(c in namespace for c in "/*$?#") :
        raise SwarmposeError(f"namespace {namespace!r} must be a non-empty name without / * $ ? #")
    return f"swarmpose/{namespace}"


def _base(config_file: str | None) -> zenoh.Config:
    if config_file is None:
        return zenoh.Config()
    path = Path(config_file)
    if not path.is_file():
        raise SwarmposeError(f"{config_file}: no such Zenoh configuration file")
    try:
        return zenoh.Config.from_file(str(path))
    except Exception as exc:  # zenoh raises ZError with the parser's message
        raise SwarmposeError(f"{config_file}: invalid Zenoh configuration: {exc}") from None


def _insert(conf: zenoh.Config, key: str, value: Any) -> None:
    conf.insert_json5(key, json.dumps(value))


def _common(conf: zenoh.Config, lease_ms: int) -> None:
    _insert(conf, "scouting/multicast/enabled", False)
    _insert(conf, "scouting/delay", 0)
    _insert(conf, "transport/link/tx/lease", lease_ms)
    _insert(conf, "transport/link/tx/keep_alive", 4)


def _security(conf: zenoh.Config, security: Security, router: bool) -> None:
    """Write ``security`` into ``conf``.

    A client with a certificate does mutual TLS (``enable_mtls`` must be set on both
    sides in Zenoh 1.x).  A router uses its certificate both to listen and to open links
    to other routers, so that with ``mtls`` linked routers identify each other by it.
    """
    if security.tls_ca:
        _insert(conf, f"{TLS}/root_ca_certificate", security.tls_ca)
    if security.tls_cert and security.tls_key:
        if router:
            _insert(conf, f"{TLS}/listen_certificate", security.tls_cert)
            _insert(conf, f"{TLS}/listen_private_key", security.tls_key)
        _insert(conf, f"{TLS}/connect_certificate", security.tls_cert)
        _insert(conf, f"{TLS}/connect_private_key", security.tls_key)
        if not router:
            _insert(conf, f"{TLS}/enable_mtls", True)
    if router and security.mtls:
        _insert(conf, f"{TLS}/enable_mtls", True)
    if security.user is not None and security.password is not None:
        _insert(conf, f"{USRPWD}/user", security.user)
        _insert(conf, f"{USRPWD}/password", security.password)
    if router and security.users_file:
        _insert(conf, f"{USRPWD}/dictionary_file", security.users_file)
    if router and security.roles is not None:
        _insert(conf, "access_control", team_policy(security.roles))


def _get(conf: zenoh.Config, key: str) -> Any:
    return json.loads(conf.get_json(key))


def _check_files(conf: zenoh.Config, source: str | None) -> None:
    """Every file the configuration names must exist (Zenoh would only time out)."""
    for key in FILE_KEYS:
        value = _get(conf, key)
        if isinstance(value, str) and not Path(value).is_file():
            where = f"{source}: " if source else ""
            raise SwarmposeError(f"{where}{key}: {value}: no such file")


def _check_router_acl(conf: zenoh.Config, source: str | None) -> None:
    """Catch the deny-by-default policies that would silently deny everything.

    Subjects matched by user name need a user dictionary.  A router that opened a link
    has no user name for its peer (user/password authenticates the opener to the
    acceptor, not the other way round): unless the policy matches routers by interface,
    protocol or zid, it must know them by certificate, i.e. mutual TLS.
    """
    acl = _get(conf, "access_control")
    if not acl.get("enabled") or acl.get("default_permission") != "deny":
        return
    where = f"{source}: " if source else ""
    subjects = acl.get("subjects") or []
    if any(s.get("usernames") for s in subjects) and not _get(conf, f"{USRPWD}/dictionary_file"):
        raise SwarmposeError(f"{where}access control identifies clients by user name: it needs a user dictionary "
                             f"(--users-file, {USRPWD}/dictionary_file)")
    mtls = bool(_get(conf, f"{TLS}/enable_mtls"))
    if any(s.get("cert_common_names") for s in subjects) and not mtls:
        raise SwarmposeError(f"{where}access control by certificate common name needs mutual TLS "
                             f"(--mtls, {TLS}/enable_mtls): without it clients present no certificate")
    other_means = any(s.get(k) for s in subjects for k in ("interfaces", "zids", "link_protocols"))
    if _get(conf, "connect/endpoints") and not mtls and not other_means:
        raise SwarmposeError(f"{where}access control with links to other routers (connect) needs mutual TLS "
                             f"(--mtls, {TLS}/enable_mtls): linked routers identify each other by certificate")


def client_config(
    connect: list[str], config_file: str | None = None, lease_ms: int = DEFAULT_LEASE_MS,
    connect_timeout_ms: int = DEFAULT_CONNECT_TIMEOUT_MS, security: Security | None = None,
) -> zenoh.Config:
    """A client of the routers at ``connect`` (``tcp/host:port``, ``tls/host:port``).

    With ``connect`` empty the endpoints must come from ``config_file``.
    """
    conf = _base(config_file)
    _insert(conf, "mode", "client")
    if connect:
        _insert(conf, "connect/endpoints", list(connect))
    elif not _get(conf, "connect/endpoints"):
        raise SwarmposeError("no router to connect to: give --connect ENDPOINT or connect/endpoints in --config")
    _insert(conf, "connect/timeout_ms", connect_timeout_ms)
    _insert(conf, "listen/endpoints", [])
    _common(conf, lease_ms)
    if security is not None:
        _security(conf, security, router=False)
    _check_files(conf, config_file)
    return conf


def router_config(listen: list[str], connect: list[str] | None = None, config_file: str | None = None,
                  lease_ms: int = DEFAULT_LEASE_MS, security: Security | None = None) -> zenoh.Config:
    """A router listening on ``listen`` and, optionally, linked to other routers at ``connect``."""
    conf = _base(config_file)
    _insert(conf, "mode", "router")
    if listen:
        _insert(conf, "listen/endpoints", list(listen))
    if connect:
        _insert(conf, "connect/endpoints", list(connect))
    _common(conf, lease_ms)
    if security is not None:
        _security(conf, security, router=True)
    _check_files(conf, config_file)
    _check_router_acl(conf, config_file)
    return conf


def open_session(conf: zenoh.Config, what: str) -> zenoh.Session:
    """Open a session, turning Zenoh's error into a one-line :class:`SwarmposeError`."""
    try:
        return zenoh.open(conf)
    except Exception as exc:
        raise SwarmposeError(f"{what}: cannot open Zenoh session: {exc}") from None
