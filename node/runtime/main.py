"""``swarmpose agent``: parse the flags, build the agent's data and estimator, run the agent.

Run as a child (``python -m swarmpose.runtime.main``) it imports the runtime and its own
estimator family only — none of the operator tools.
"""

from __future__ import annotations

import argparse
import os
import sys

from swarmpose.errors import SwarmposeError
from swarmpose.problem.agent_file import AgentData, AgentFile, ScenarioAgent, classify_configs
from swarmpose.problem.scenario import Scenario, load_scenario
from swarmpose.runtime import zconfig
from swarmpose.runtime.arguments import Parser, non_negative_int, positive
from swarmpose.runtime.lifecycle import stop_on_signals, watch_parent
from swarmpose.runtime.security import add_security_options, security_from_args
from swarmpose.runtime.settings import AgentSettings, make_agent

# Scenarios parsed before this process was forked from the zygote (swarmpose.runtime.zygote), by
# path, with the (mtime, size) they were read at: a changed file is read again.
_PRELOADED: dict[str, tuple[tuple[int, int], Scenario]] = {}


def _stamp(path: str) -> tuple[int, int]:
    st = os.stat(path)
    return st.st_mtime_ns, st.st_size


def preload_scenario(path: str) -> None:
    """Parse ``path`` now, so that the agents forked from this process afterwards find it parsed
    (every agent of a team reads the same file: once in the zygote instead of once per agent)."""
    try:
        _PRELOADED[path] = (_stamp(path), load_scenario(path))
    except (OSError, SwarmposeError):
        pass  # each agent reads it itself and reports the error on its own


def _scenario(path: str) -> Scenario:
    hit = _PRELOADED.get(path)
    try:
        if hit is not None and hit[0] == _stamp(path):
            return hit[1]
    except OSError:
        pass
    return load_scenario(path)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("agent", help="run one agent process (a Zenoh client)")
    p.add_argument("--scenario", default=None, help="scenario file (the agent reads only its own measurements)")
    p.add_argument("--id", type=int, default=None, help="this agent's id (with --scenario)")
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="router endpoint (repeatable; or connect/endpoints in a Zenoh --config)")
    p.add_argument("--namespace", default="default", help="key-space namespace of the team (swarmpose/<ns>/...)")
    p.add_argument("--config", action="append", default=[], metavar="FILE",
                   help="repeatable: a per-agent file (swarmpose-agent/1, from `scenario split`; replaces "
                        "--scenario/--id) or a Zenoh JSON5 configuration applied first")
    p.add_argument("--handshake-timeout", type=positive, default=30.0, metavar="S",
                   help="give up when a neighbour has not answered the start-up round after S seconds")
    p.add_argument("--connect-timeout", type=positive, default=zconfig.DEFAULT_CONNECT_TIMEOUT_MS / 1000.0,
                   metavar="S", help="give up when no router at --connect has accepted the session after S seconds "
                                     "(spawn gives its agents its whole --timeout: its router may be restarting)")
    AgentSettings.add_arguments(p)
    p.add_argument("--seed", type=non_negative_int, default=None, help="seed of the injected faults (default: random)")
    add_security_options(p)
    p.add_argument("--watch-parent", type=int, default=None, metavar="PID", help=argparse.SUPPRESS)
    p.set_defaults(func=run)


def agent_data(args: argparse.Namespace, agent_file: AgentFile | None) -> AgentData:
    """The agent's data: its per-agent file, or its part of --scenario/--id."""
    if agent_file is not None:
        if args.scenario is not None or args.id is not None:
            raise SwarmposeError("a per-agent --config file replaces --scenario/--id; give one or the other")
        return agent_file
    if args.scenario is None or args.id is None:
        raise SwarmposeError("give --scenario FILE --id I, or --config AGENT_FILE (from `swarmpose scenario split`)")
    return ScenarioAgent(_scenario(args.scenario), args.id)


def run(args: argparse.Namespace) -> int:
    agent_file, zenoh_file = classify_configs(args.config)
    security = security_from_args(args)
    agent = make_agent(agent_data(args, agent_file), AgentSettings.from_namespace(args), namespace=args.namespace,
                       connect=args.connect or [], config_file=zenoh_file, security=security,
                       handshake_timeout_s=args.handshake_timeout,
                       connect_timeout_s=args.connect_timeout, seed=args.seed)
    stop_on_signals(agent.stopping)
    if args.watch_parent is not None:
        watch_parent(args.watch_parent, agent.stopping)
    return agent.run()


def main(argv: list[str] | None = None) -> int:
    """``python -m swarmpose.runtime.main ...``: the agent alone, without importing the operator tools."""
    parser = Parser(prog="swarmpose")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(["agent", *(sys.argv[1:] if argv is None else argv)])
    try:
        return int(args.func(args) or 0)
    except SwarmposeError as exc:
        print(f"swarmpose agent: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
