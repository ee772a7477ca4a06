"""``swarmpose deploy plan|certs``: recipes for running a team across machines.

* ``deploy plan INVENTORY.toml --scenario SCENARIO --out-dir DIR`` writes, per host, the
  per-agent files, Zenoh configurations, credentials, certificates, the exact commands and
  systemd units (:mod:`swarmpose.tools.deployment.plan`; inventory format in
  :mod:`swarmpose.tools.deployment.inventory`).
* ``deploy certs --out-dir DIR`` makes a development CA, router (server) certificates with the
  given host names / IPs as subject alternative names, and client certificates for
  mutual TLS (:mod:`swarmpose.tools.deployment.certs`).
"""

from __future__ import annotations

import argparse

from swarmpose.errors import SwarmposeError
from swarmpose.problem.scenario import load_scenario
from swarmpose.runtime.arguments import output_dir, positive_int
from swarmpose.tools.deployment.inventory import load_inventory
from swarmpose.tools.deployment.plan import write_plan


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("deploy", help="deployment recipes: per-host plans, development certificates")
    deploy = parser.add_subparsers(dest="deploy_command", metavar="ACTION", required=True)

    plan = deploy.add_parser("plan", help="per-host agent files, configurations, commands and systemd units")
    plan.add_argument("inventory", metavar="INVENTORY.toml",
                      help="hosts, their routers and agents, security (format: deploy/inventory.example.toml)")
    plan.add_argument("--scenario", required=True, help="the scenario to deploy (split into per-agent files)")
    plan.add_argument("--out-dir", required=True, metavar="DIR", type=output_dir,
                      help="a new (or empty) folder for the plan")
    plan.set_defaults(func=_plan)

    certs = deploy.add_parser("certs", help="a development CA and router/client certificates (PEM)")
    certs.add_argument("--out-dir", required=True, metavar="DIR", type=output_dir,
                       help="folder for the CA and the certificates (PEM; keys mode 0600)")
    certs.add_argument("--router", action="append", default=None, metavar="NAME[=HOST,IP,...]",
                       help="a router certificate and the names/addresses clients dial (repeatable; "
                            "localhost and 127.0.0.1 are always included; default: router)")
    certs.add_argument("--client", action="append", default=[], metavar="NAME",
                       help="a client certificate for mutual TLS, common name NAME (repeatable)")
    certs.add_argument("--days", type=positive_int, default=365, help="validity in days (default 365)")
    certs.set_defaults(func=_certs)


def parse_router(spec: str) -> tuple[str, list[str]]:
    """``NAME`` or ``NAME=host,ip,...`` → (name, subject alternative names)."""
    name, _, names = spec.partition("=")
    if not name:
        raise SwarmposeError(f"--router {spec!r}: expected NAME or NAME=HOST,IP,...")
    return name, [n for n in names.split(",") if n]


def _plan(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    inventory = load_inventory(args.inventory, scenario.agents())
    plan = write_plan(inventory, scenario, args.out_dir)
    for host in plan["hosts"]:
        print(f"{args.out_dir}/{host['dir']}: router at {host['address']}:{plan['port']}, agents {host['agents']}")
    if plan["observer"]:
        print(f"{args.out_dir}/observer: observer via {plan['observer']['router']}")
    sec = ", ".join(k for k, v in plan["security"].items() if v) or "none (plain TCP)"
    print(f"security: {sec}; see each host's README.txt")
    return 0


def _certs(args: argparse.Namespace) -> int:
    routers = dict(parse_router(spec) for spec in (args.router or ["router"]))
    from swarmpose.tools.deployment.certs import make_pki  # cryptography, only for this command

    pki = make_pki(args.out_dir, routers, args.client, args.days)
    print(f"CA: {pki.ca.cert} (key {pki.ca.key}: keep it off the robots)")
    for kind, issued in (("router", pki.routers), ("client", pki.clients)):
        for name, paths in issued.items():
            print(f"{kind} {name}: {paths.cert}, {paths.key}")
    return 0
