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
import re
from pathlib import Path
from typing import Any

import zenoh

from swarmpose.errors import SwarmposeError, read_text
from swarmpose.runtime.heap import one_arena
from swarmpose.runtime.security import Security, team_policy
from swarmpose.runtime.zerrors import zenoh_errors, zenoh_message

DEFAULT_LEASE_MS = 1000
DEFAULT_CONNECT_TIMEOUT_MS = 10000
# A link's transmission batch.  Zenoh's default (64 KiB) suits bulk data; a swarmpose state is a few
# hundred bytes, and each of a link's 16 queue slots can hold a batch that later bursts write deeper
# into, so a router's resident memory creeps for minutes towards 1 MiB a link.  16 KiB still batches
# dozens of states; larger messages are fragmented.  A link uses the smaller of its two ends' sizes.
BATCH = "transport/link/tx/batch_size"
ZENOH_BATCH_BYTES = 65535
TX_BATCH_BYTES = 16384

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


# Zenoh's JSON5 parser recurses once a level and overflows its stack (a segmentation fault) on
# nesting far deeper than this; a configuration has about five levels.
MAX_NESTING = 100
_NESTING_TOKENS = re.compile(r""""(?:[^"\\]|\\.)*"|'(?:[^'\\]|\\.)*'|//[^\n]*|/\*.*?\*/|[\[\]{}]""", re.DOTALL)


def _nesting(text: str) -> int:
    """How deep ``[`` and ``{`` nest in JSON5 text, outside strings and comments."""
    depth = deepest = 0
    for token in _NESTING_TOKENS.finditer(text):
        bracket = token.group()
        if bracket in ("[", "{"):
            depth += 1
            deepest = max(deepest, depth)
        elif bracket in ("]", "}"):
            depth -= 1
    return deepest


def _base(config_file: str | None) -> zenoh.Config:
    if config_file is None:
        return zenoh.Config()
    path = Path(config_file)
    if not path.is_file():
        raise SwarmposeError(f"{config_file}: no such Zenoh configuration file")
    if _nesting(read_text(path, "--config")) > MAX_NESTING:
        raise SwarmposeError(f"{config_file}: invalid Zenoh configuration: nested deeper than {MAX_NESTING} levels")
    try:
        return zenoh.Config.from_file(str(path))
    except zenoh.ZError as exc:
        message = zenoh_message(exc)
        where = f"{config_file}:{message.line}" if message.line is not None else config_file
        column = f" (column {message.column})" if message.column is not None else ""
        raise SwarmposeError(f"{where}: invalid Zenoh configuration: {message.text}{column}") from None


def _insert(conf: zenoh.Config, key: str, value: Any) -> None:
    """Set ``key`` (a flag's value, or swarmpose's own); Zenoh's refusal names the key, never the value
    (it may be a password)."""
    with zenoh_errors(f"Zenoh configuration {key}"):
        conf.insert_json5(key, json.dumps(value))


def _common(conf: zenoh.Config, lease_ms: int) -> None:
    _insert(conf, "scouting/multicast/enabled", False)
    _insert(conf, "scouting/delay", 0)
    _insert(conf, "transport/link/tx/lease", lease_ms)
    _insert(conf, "transport/link/tx/keep_alive", 4)
    if _get(conf, BATCH) == ZENOH_BATCH_BYTES:  # a --config file's own batch size is kept
        _insert(conf, BATCH, TX_BATCH_BYTES)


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


def configured_endpoints(conf: zenoh.Config, key: str) -> list[str]:
    """The endpoints under ``key`` (a list, or lists per mode)."""
    value = _get(conf, key)
    lists = value.values() if isinstance(value, dict) else [value]
    return [e for endpoints in lists if isinstance(endpoints, list) for e in endpoints if isinstance(e, str)]


def open_session(conf: zenoh.Config, what: str) -> zenoh.Session:
    """Open a session; Zenoh's error becomes a one-line :class:`SwarmposeError` saying what the session
    was to listen on (a router) or connect to (a client).  Every thread of the process allocates from
    one malloc arena from then on (:func:`swarmpose.runtime.heap.one_arena`), set before the session
    starts Zenoh's threads: a swarmpose process opens one session and lives with it."""
    one_arena()
    router = _get(conf, "mode") == "router"
    key, verb = ("listen/endpoints", "listen on") if router else ("connect/endpoints", "connect to")
    endpoints = ", ".join(configured_endpoints(conf, key)) or "(none)"
    with zenoh_errors(f"{what}: cannot open Zenoh session ({verb} {endpoints})"):
        return zenoh.open(conf)
