"""``swarmpose agent``: parse the flags, build the local problem and estimator, run the agent."""

from __future__ import annotations

import argparse

from swarmpose.runtime import zconfig
from swarmpose.runtime.agent import Agent, AgentOptions
from swarmpose.runtime.faults import Delay, Pause, ReceiveFaults
from swarmpose.runtime.lifecycle import stop_on_signals, watch_parent
from swarmpose.runtime.families import (
    CONSISTENCY_OPTIONS, ESTIMATORS, GN_METHODS, MODES, TRANSLATION_LAWS, make_estimator, make_gauss_newton,
)
from swarmpose.problem.agent_file import classify_configs
from swarmpose.errors import SwarmposeError
from swarmpose.problem.local import LocalProblem, local_problem
from swarmpose.problem.scenario import load_scenario
from swarmpose.runtime.security import add_security_options, security_from_args


DEFAULT_RATE_HZ = 100.0


def add_estimator_options(p: argparse.ArgumentParser) -> None:
    """Flags shared by ``agent``, ``spawn`` and ``demo``."""
    p.add_argument("--estimator", choices=ESTIMATORS, default="consensus",
                   help="consensus (the paper's law) or gauss-newton (distributed maximum likelihood, owners)")
    p.add_argument("--gn-init", choices=["chordal", "given"], default="chordal",
                   help="gauss-newton start: distributed chordal initialisation, or the scenario's initial estimate")
    p.add_argument("--gn-method", choices=GN_METHODS, default="block",
                   help="gauss-newton: barrier-free block updates, or lock-step PS with two-level CG (docs/distributed.md)")
    p.add_argument("--mode", choices=MODES, default="pose",
                   help="translation: rotations known (paper case 1); rotation: law (3b); pose: (3b)+(21)")
    p.add_argument("--translation-law", choices=TRANSLATION_LAWS, default="21")
    p.add_argument("--consistency", choices=CONSISTENCY_OPTIONS, default="pairwise")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help=f"update rate; 0 = as fast as possible (default {DEFAULT_RATE_HZ:g}, and 0 for the "
                        "lock-step --gn-method two-level, whose stages only wait for messages)")
    p.add_argument("--step-size", type=float, default=None, metavar="EPS", help="Euler step ε (default: the safe rule)")
    p.add_argument("--lease-ms", type=int, default=zconfig.DEFAULT_LEASE_MS,
                   help="Zenoh link lease: a frozen agent is seen as gone after about this long")


def update_rate(args: argparse.Namespace) -> float:
    """The agents' update rate: ``--rate``, else 0 for the two-level method, else the default."""
    if args.rate is not None:
        return args.rate
    return 0.0 if args.estimator == "gauss-newton" and args.gn_method == "two-level" else DEFAULT_RATE_HZ


def add_fault_options(p: argparse.ArgumentParser) -> None:
    """Fault injection and robustness flags shared by ``agent`` and ``spawn`` (passed through)."""
    p.add_argument("--loss", type=float, default=0.0, metavar="P", help="drop each received state with probability P")
    p.add_argument("--delay", default=None, metavar="MS[:JITTER]", help="delay received states by MS ± JITTER ms")
    p.add_argument("--pause-after", default=None, metavar="K:SECONDS",
                   help="after iteration K stop updating and publishing for SECONDS")
    p.add_argument("--stale-after", type=float, default=1.0, metavar="S",
                   help="report a silent neighbour as stale after S seconds (its last value is still used)")
    p.add_argument("--telemetry", default=None, metavar="DIR", help="append a per-iteration CSV to DIR/agent_<id>.csv")
    p.add_argument("--no-resume", action="store_true",
                   help="start from the scenario's initial estimate even if neighbours hold a newer one")


FAULT_FLAGS = ("loss", "delay", "pause_after", "stale_after", "telemetry")


def fault_arguments(args: argparse.Namespace) -> list[str]:
    """The fault flags of ``args`` as agent command-line arguments (for ``spawn``)."""
    out: list[str] = []
    for name in FAULT_FLAGS:
        value = getattr(args, name, None)
        if value is not None:
            out += [f"--{name.replace('_', '-')}", str(value)]
    if getattr(args, "no_resume", False):
        out.append("--no-resume")
    return out


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("agent", help="run one agent process (a Zenoh client)")
    p.add_argument("--scenario", default=None, help="scenario file (the agent reads only its own measurements)")
    p.add_argument("--id", type=int, default=None, help="this agent's id (with --scenario)")
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="router endpoint (repeatable; or connect/endpoints in a Zenoh --config)")
    p.add_argument("--namespace", default="default")
    p.add_argument("--config", action="append", default=[], metavar="FILE",
                   help="repeatable: a per-agent file (swarmpose-agent/1, from `scenario split`; replaces "
                        "--scenario/--id) or a Zenoh JSON5 configuration applied first")
    p.add_argument("--handshake-timeout", type=float, default=30.0, metavar="S")
    add_estimator_options(p)
    add_fault_options(p)
    p.add_argument("--seed", type=int, default=None, help="seed of the injected faults (default: random)")
    add_security_options(p)
    p.add_argument("--watch-parent", type=int, default=None, metavar="PID", help=argparse.SUPPRESS)
    p.set_defaults(func=run)


def _problem(args: argparse.Namespace, agent_file: LocalProblem | None) -> LocalProblem:
    """The agent's local problem: from its per-agent file, or from --scenario/--id."""
    if agent_file is not None:
        if args.scenario is not None or args.id is not None:
            raise SwarmposeError("a per-agent --config file replaces --scenario/--id; give one or the other")
        return agent_file
    if args.scenario is None or args.id is None:
        raise SwarmposeError("give --scenario FILE --id I, or --config AGENT_FILE (from `swarmpose scenario split`)")
    return local_problem(load_scenario(args.scenario), args.id)


def run(args: argparse.Namespace) -> int:
    agent_file, zenoh_file = classify_configs(args.config)
    security = security_from_args(args)
    if args.estimator == "gauss-newton":
        if args.scenario is None or args.id is None:
            raise SwarmposeError("--estimator gauss-newton runs from --scenario FILE --id I")
        estimator = make_gauss_newton(load_scenario(args.scenario), args.id, args.gn_init, args.gn_method)
    else:
        estimator = make_estimator(_problem(args, agent_file), args.estimator, args.mode, args.translation_law,
                                   args.consistency, args.step_size)
    options = AgentOptions(
        namespace=args.namespace, connect=args.connect or [], config_file=zenoh_file, rate_hz=update_rate(args),
        lease_ms=args.lease_ms, handshake_timeout_s=args.handshake_timeout, stale_after_s=args.stale_after,
        faults=ReceiveFaults(args.loss, Delay.parse(args.delay) if args.delay else Delay(), args.seed),
        pause=Pause.parse(args.pause_after) if args.pause_after else None,
        telemetry_dir=args.telemetry, resume=not args.no_resume, security=security,
    )
    agent = Agent(estimator, options)
    stop_on_signals(agent.stop)
    if args.watch_parent is not None:
        watch_parent(args.watch_parent, agent.stop)
    return agent.run()


def main(argv: list[str] | None = None) -> int:
    """``python -m swarmpose.runtime.main ...``: the agent alone, without importing the operator tools."""
    import sys

    from swarmpose.errors import SwarmposeError

    parser = argparse.ArgumentParser(prog="swarmpose")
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
