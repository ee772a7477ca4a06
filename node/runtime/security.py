"""Transport security of swarmpose processes: TLS files, user/password, the router's access control.

The explicit flags of ``agent``, ``router`` and ``observe`` (``--tls-ca``, ``--tls-cert``,
``--tls-key``, ``--user``, ``--password-file``; the router also ``--mtls``, ``--users-file``
and ``--acl``) are collected into one :class:`Security`, which :mod:`swarmpose.runtime.zconfig` writes
into the Zenoh configuration.  Passwords are only ever read from files — never taken from
the command line, never printed — and every named file is checked here so that a typo
gives a one-line error naming the flag and the file instead of Zenoh's connect timeout.

The access-control policy (:func:`team_policy`) is swarmpose's standard one for a router,
with ``default_permission: deny``:

* agent ``a`` (a user name) may publish, declare queryables, reply and declare liveliness
  tokens only under its own keys ``swarmpose/<ns>/agent/<a's id>/**`` and
  ``swarmpose/<ns>/alive/<a's id>`` — a compromised agent cannot publish another's state
  or serve another's measurements;
* every agent may also serve (queryable, reply) ``swarmpose/<ns>/agent/*/state``: an agent
  keeps its neighbours' last states for them and hands them back when one restarts;
* agents and observers may subscribe and query anything under ``swarmpose/<ns>/**`` and
  receive what they subscribed to or asked for;
* observers can do nothing else (no put, no queryable, no token: they cannot publish a
  state nor serve fake measurements);
* linked routers, identified by the common name of their TLS certificate (mutual TLS: a
  router that opened a link has no user name for its peer, see docs/deployment.md), may
  exchange everything under ``swarmpose/<ns>/**`` and the routers' own liveliness tokens
  ``swarmpose/@routers/<zid>`` (:mod:`swarmpose.router.relink`).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarmpose.errors import SwarmposeError, parse_json, read_text

ACL_FORMAT = "swarmpose-acl/1"
# Every swarmpose router's liveliness token, ``<ROUTER_TOKENS>/<zid>``: how linked routers check that a
# link carries their declarations (swarmpose.router.relink).  The ``@`` chunk keeps it out of every wildcard.
ROUTER_TOKENS = "swarmpose/@routers"

# Message kinds of Zenoh 1.x access control (config key access_control/rules[*]/messages).
READ_IN = ["declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query"]
READ_OUT = ["put", "delete", "query", "reply", "liveliness_token", "declare_subscriber", "declare_queryable"]
WRITE_IN = ["put", "delete", "declare_queryable", "reply", "liveliness_token"]
HOLD_IN = ["declare_queryable", "reply"]
ALL_MESSAGES = sorted(set(READ_IN) | set(READ_OUT) | set(WRITE_IN))


@dataclass(frozen=True)
class Roles:
    """Who may do what at a router: agent user → agent id, observer users, router certificate names."""

    namespace: str
    agents: dict[str, int]
    observers: list[str]
    routers: list[str]


@dataclass(frozen=True)
class Security:
    """TLS files, credentials and (routers) the user dictionary and roles of one process."""

    tls_ca: str | None = None
    tls_cert: str | None = None
    tls_key: str | None = None
    mtls: bool = False
    user: str | None = None
    password: str | None = field(default=None, repr=False)  # never shown, even in a traceback
    users_file: str | None = None
    roles: Roles | None = None


def _existing_file(path: str | None, flag: str) -> str | None:
    if path is None:
        return None
    p = Path(path)
    if not p.is_file():
        raise SwarmposeError(f"{flag} {path}: no such file")
    try:
        with open(p, "rb"):
            pass
    except OSError as exc:
        raise SwarmposeError(f"{flag} {path}: cannot read: {exc.strerror}") from None
    return str(p.resolve())


def read_password(path: str) -> str:
    """The password in ``path``: its first line, without the line break; it must not be empty."""
    lines = read_text(path, "--password-file").splitlines()
    if not lines or not lines[0]:
        raise SwarmposeError(f"--password-file {path}: the first line (the password) is empty")
    return lines[0]


def check_user(user: str, where: str) -> str:
    """A user name usable in a Zenoh ``user:password`` dictionary line."""
    if not user or ":" in user or any(c.isspace() for c in user):
        raise SwarmposeError(f"{where}: user name {user!r} must be non-empty, without ':' or spaces")
    return user


def _is_agent_id(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def load_roles(path: str) -> Roles:
    """Read a ``swarmpose-acl/1`` roles file (JSON), written by ``deploy plan`` or by hand."""
    doc = parse_json(read_text(path, "--acl"), path)
    if not isinstance(doc, dict) or doc.get("format") != ACL_FORMAT:
        raise SwarmposeError(f"{path}: format: expected {ACL_FORMAT!r}")
    namespace = doc.get("namespace", "default")
    agents = doc.get("agents", {})
    observers = doc.get("observers", [])
    routers = doc.get("routers", [])
    if not isinstance(namespace, str) or not namespace or any(c in namespace for c in "/*$?#"):
        raise SwarmposeError(f"{path}: namespace: expected a name without / * $ ? #")
    if not isinstance(agents, dict) or not all(_is_agent_id(v) for v in agents.values()):
        raise SwarmposeError(f"{path}: agents: expected an object mapping user names to agent ids")
    for key, value in (("observers", observers), ("routers", routers)):
        if not isinstance(value, list) or not all(isinstance(u, str) for u in value):
            raise SwarmposeError(f"{path}: {key}: expected a list of names")
    for user in [*agents, *observers]:
        check_user(user, f"{path}: agents/observers")
    return Roles(namespace=namespace, agents=dict(agents), observers=list(observers), routers=list(routers))


def team_policy(roles: Roles) -> dict[str, Any]:
    """The Zenoh ``access_control`` section of swarmpose's standard policy (see the module doc)."""
    prefix = f"swarmpose/{roles.namespace}"
    rules: list[dict[str, Any]] = [
        {"id": "read", "permission": "allow", "flows": ["ingress"], "messages": READ_IN, "key_exprs": [f"{prefix}/**"]},
        {"id": "deliver", "permission": "allow", "flows": ["egress"], "messages": READ_OUT,
         "key_exprs": [f"{prefix}/**"]},
    ]
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    readers = [*roles.agents, *roles.observers]
    if readers:
        subjects.append({"id": "team", "usernames": readers})
        policies.append({"rules": ["read", "deliver"], "subjects": ["team"]})
    if roles.agents:
        rules.append({"id": "hold", "permission": "allow", "flows": ["ingress"], "messages": HOLD_IN,
                      "key_exprs": [f"{prefix}/agent/*/state"]})
        subjects.append({"id": "agents", "usernames": list(roles.agents)})
        policies.append({"rules": ["hold"], "subjects": ["agents"]})
    for user, agent in sorted(roles.agents.items(), key=lambda kv: kv[1]):
        rules.append({"id": f"write-{user}", "permission": "allow", "flows": ["ingress"], "messages": WRITE_IN,
                      "key_exprs": [f"{prefix}/agent/{agent}/**", f"{prefix}/alive/{agent}"]})
        subjects.append({"id": f"user-{user}", "usernames": [user]})
        policies.append({"rules": [f"write-{user}"], "subjects": [f"user-{user}"]})
    if roles.routers:
        rules.append({"id": "link", "permission": "allow", "flows": ["ingress", "egress"], "messages": ALL_MESSAGES,
                      "key_exprs": [f"{prefix}/**", f"{ROUTER_TOKENS}/*"]})
        subjects.append({"id": "routers", "cert_common_names": list(roles.routers)})
        policies.append({"rules": ["link"], "subjects": ["routers"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


def add_security_options(p: argparse.ArgumentParser, router: bool = False) -> None:
    """The explicit security flags (``router=True`` adds the router-only ones)."""
    g = p.add_argument_group("security (TLS endpoints are tls/HOST:PORT)")
    g.add_argument("--tls-ca", default=None, metavar="CA.pem",
                   help="certificate authority that signed the router certificates (and, with mTLS, the clients')")
    g.add_argument("--tls-cert", default=None, metavar="CERT.pem",
                   help="this process's certificate (router: its server certificate; client: enables mutual TLS)")
    g.add_argument("--tls-key", default=None, metavar="KEY.pem", help="private key of --tls-cert")
    g.add_argument("--user", default=None,
                   help="user name to authenticate with (at the router; a router: at the routers it links to)")
    g.add_argument("--password-file", default=None, metavar="FILE",
                   help="file whose first line is the password of --user (never give a password on the command line)")
    if router:
        g.add_argument("--mtls", action="store_true", help="require a client certificate signed by --tls-ca")
        g.add_argument("--users-file", default=None, metavar="FILE",
                       help="user:password lines; every client must authenticate with one of them")
        g.add_argument("--acl", default=None, metavar="ROLES.json",
                       help=f"{ACL_FORMAT} roles file: enable the standard access-control policy")


def security_from_args(args: argparse.Namespace) -> Security:
    """Validate the security flags of a parsed command line (files exist, pairs complete)."""
    if (args.tls_cert is None) != (args.tls_key is None):
        raise SwarmposeError("--tls-cert and --tls-key go together")
    if (args.user is None) != (args.password_file is None):
        raise SwarmposeError("--user and --password-file go together")
    mtls = bool(getattr(args, "mtls", False))
    if mtls and (args.tls_ca is None or args.tls_cert is None):
        raise SwarmposeError("--mtls needs --tls-ca (to verify clients) and --tls-cert/--tls-key")
    users_file = getattr(args, "users_file", None)
    acl = getattr(args, "acl", None)
    return Security(
        tls_ca=_existing_file(args.tls_ca, "--tls-ca"),
        tls_cert=_existing_file(args.tls_cert, "--tls-cert"),
        tls_key=_existing_file(args.tls_key, "--tls-key"),
        mtls=mtls,
        user=check_user(args.user, "--user") if args.user is not None else None,
        password=read_password(args.password_file) if args.password_file is not None else None,
        users_file=_existing_file(users_file, "--users-file"),
        roles=load_roles(acl) if acl is not None else None,
    )
