"""An agent's settings as one typed object: the estimator, its family's options, rate, lease, faults.

The ``agent`` command parses them, ``spawn`` and the benchmarks hold them and pass them on to
each child (:meth:`AgentSettings.argv`), and :func:`make_agent` turns them into a running
:class:`~swarmpose.runtime.agent.Agent`; the flags are declared once, on the fields
(:mod:`swarmpose.runtime.flags`).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from swarmpose.errors import UsageError
from swarmpose.families import FAMILIES, family
from swarmpose.runtime import zconfig
from swarmpose.runtime.agent import Agent, RuntimeOptions
from swarmpose.runtime.arguments import fraction_below_one, positive
from swarmpose.runtime.faults import Delay, Pause, ReceiveFaults
from swarmpose.runtime.flags import add_flags, flag, flag_fields, from_namespace, to_argv
from swarmpose.runtime.lease import AUTO as AUTO_LEASE
from swarmpose.runtime.lease import lease_flag, resolve_lease_ms
from swarmpose.runtime.pacing import AUTO, AUTO_CAP_HZ, rate_flag
from swarmpose.runtime.security import Security

if TYPE_CHECKING:
    from swarmpose.problem.agent_file import AgentData


@dataclass(frozen=True)
class FaultSettings:
    """Fault injection and robustness flags of an agent (``--loss``, ``--delay``, …)."""

    loss: float = flag(0.0, "--loss", "drop each received state with probability P", metavar="P",
                       parse=fraction_below_one)
    delay: str | None = flag(None, "--delay", "delay received states by MS ± JITTER ms", metavar="MS[:JITTER]")
    pause_after: str | None = flag(None, "--pause-after", "after iteration K stop updating and publishing for "
                                   "SECONDS", metavar="K:SECONDS")
    stale_after: float = flag(1.0, "--stale-after", "report a silent neighbour as stale after S seconds (its last "
                              "value is still used)", metavar="S", parse=positive)
    telemetry: str | None = flag(None, "--telemetry", "append a per-iteration CSV to DIR/agent_<id>.csv",
                                 metavar="DIR")
    no_resume: bool = flag(False, "--no-resume", "start from the scenario's initial estimate even if neighbours "
                           "(or the --state-dir file) hold a newer one", switch=True)
    state_dir: str | None = flag(None, "--state-dir", "keep this agent's latest state and counters in "
                                 "DIR/agent-<id>.json and start from it when it is newer than what the neighbours "
                                 "hold (a file of another agent, team or format is refused)", metavar="DIR")


@dataclass(frozen=True)
class AgentSettings:
    """Everything that decides how an agent estimates, besides where it connects.

    ``family_options`` are the options of the chosen estimator's family
    (:class:`~swarmpose.consensus.options.ConsensusOptions`,
    :class:`~swarmpose.gauss_newton.options.GaussNewtonOptions`); None means its defaults.
    """

    estimator: str = flag("consensus", "--estimator", "consensus (the paper's law) or gauss-newton (distributed "
                          "maximum likelihood of robot trajectories: the scenario's owner map)",
                          choices=tuple(FAMILIES))
    rate: float | str | None = flag(None, "--rate", "update rate in Hz; 0 = as fast as possible; auto = up to 100 Hz, "
                                    "slowing down while received states queue (default auto, and 0 for the "
                                    "lock-step --gn-method two-level, whose stages only wait for messages)",
                                    metavar="HZ|auto", parse=rate_flag)
    lease_ms: int | str = flag(AUTO_LEASE, "--lease-ms", "Zenoh link lease: a frozen agent is seen as gone after "
                               "about this long; auto = fitted to the processes sharing this host's cores (1000 for "
                               "one agent on an idle host; spawn fits it to the whole team)", metavar="MS|auto",
                               parse=lease_flag)
    faults: FaultSettings = field(default_factory=FaultSettings)
    family_options: Any = None

    def options(self) -> Any:
        """The estimator family's options (its defaults when none were given)."""
        if self.family_options is not None:
            return self.family_options
        return family(self.estimator).options()

    def rate_hz(self) -> float | str:
        """``--rate``, else the family's default for its options: Hz, or ``auto``."""
        return self.rate if self.rate is not None else family(self.estimator).default_rate_hz(self.options())

    def argv(self) -> list[str]:
        """The agent flags that reproduce these settings in a child process."""
        return [*to_argv(self), *to_argv(self.faults), *to_argv(self.options())]

    @staticmethod
    def add_arguments(parser: argparse.ArgumentParser) -> None:
        """The flags of every field: estimator, rate, lease, each family's options, faults."""
        add_flags(parser, AgentSettings)
        for name in FAMILIES:
            add_flags(parser.add_argument_group(f"{name} estimator"), family(name).options)
        add_flags(parser.add_argument_group("faults and robustness"), FaultSettings)

    @staticmethod
    def from_namespace(args: argparse.Namespace) -> AgentSettings:
        """The settings of parsed :meth:`add_arguments` flags; another family's flag or value is a
        :class:`~swarmpose.errors.UsageError`."""
        _refuse_other_families(args)
        options = from_namespace(family(args.estimator).options, args)
        return from_namespace(AgentSettings, args, faults=from_namespace(FaultSettings, args), family_options=options)

    def runtime(self, namespace: str = "default", connect: list[str] | None = None, config_file: str | None = None,
                security: Security | None = None, handshake_timeout_s: float = 30.0,
                connect_timeout_s: float = zconfig.DEFAULT_CONNECT_TIMEOUT_MS / 1000.0,
                seed: int | None = None) -> RuntimeOptions:
        """The agent process's run-time options for these settings and the given connection."""
        f = self.faults
        rate = self.rate_hz()
        return RuntimeOptions(
            namespace=namespace, connect=list(connect or []), config_file=config_file,
            rate_hz=AUTO_CAP_HZ if rate == AUTO else float(rate), adaptive_rate=rate == AUTO,
            lease_ms=resolve_lease_ms(self.lease_ms, processes=1), handshake_timeout_s=handshake_timeout_s,
            connect_timeout_s=connect_timeout_s,
            stale_after_s=f.stale_after,
            faults=ReceiveFaults(f.loss, Delay.parse(f.delay) if f.delay else Delay(), seed),
            pause=Pause.parse(f.pause_after) if f.pause_after else None, telemetry_dir=f.telemetry,
            resume=not f.no_resume, state_dir=f.state_dir, security=security)


def _refuse_other_families(args: argparse.Namespace) -> None:
    """Refuse what only another estimator family takes: a flag shared by two families (merged by
    :func:`~swarmpose.runtime.flags.add_flags`, e.g. ``--robust``) with a choice that is not the chosen
    family's, or a flag of another family set away from its default."""
    chosen = args.estimator
    own = {f.name: spec for f, spec in flag_fields(family(chosen).options)}
    for dest, spec in own.items():
        value = getattr(args, dest, None)
        if spec.choices is not None and value is not None and value not in spec.choices:
            raise UsageError(f"{spec.name} {value} is not the {chosen} estimator's (it takes "
                             f"{', '.join(spec.choices)})")
    for name in FAMILIES:
        for other, spec in flag_fields(family(name).options):
            if other.name not in own and getattr(args, other.name, other.default) != other.default:
                raise UsageError(f"{spec.name} is the {name} estimator's flag, not the {chosen} estimator's")


def make_agent(data: AgentData, settings: AgentSettings = AgentSettings(), **connection: Any) -> Agent:
    """An agent process's :class:`Agent`, built from its data (a scenario and id, or a per-agent
    file) and settings; ``connection`` are the keywords of :meth:`AgentSettings.runtime`
    (``namespace``, ``connect``, ``config_file``, ``security``, ``handshake_timeout_s``,
    ``connect_timeout_s``, ``seed``).

    ``agent.run()`` blocks until ``agent.stop()`` (from another thread) or a signal handler."""
    estimator = family(settings.estimator).make_estimator(data, settings.options())
    return Agent(estimator, settings.runtime(**connection))
