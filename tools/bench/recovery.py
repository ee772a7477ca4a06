"""When did the team reconverge after each fault of a soak?  An observer tick that times it.

The team is *converged* at an observer poll when its distance to the equilibrium is below ``tol``
with every agent alive (the observer's own convergence test) and, after a kill, when the observer
holds an estimate of each killed agent from its new process (another incarnation ``inc``), not the
last one the dead process published.  For each episode (:mod:`swarmpose.tools.bench.chaos`) the
tracker records when its faults were applied and undone (the fault runner's own times), whether the
observer saw the team not converged after the fault (``seen``), and the first poll after the undoing
at which the team was converged again (``reconverged_s``), if that came before the next episode was
applied (or, for the last one, before the run ended); otherwise the episode is reported as not
recovered.  It also holds the verdict back until the soak's time is over.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarmpose.tools.bench.chaos import Episode
from swarmpose.tools.launch.spawn import FaultRunner
from swarmpose.tools.observe.observer import Observer

UNDO_ACTIONS = ("restart", "cont", "restart-router")


@dataclass
class EpisodeRecord:
    """What happened to one episode (seconds on the observer's clock)."""

    episode: Episode
    applied_s: float | None = None
    undone_s: float | None = None
    alive_s: float | None = None  # the first poll after the undoing with every agent alive
    reconverged_s: float | None = None
    seen: bool = False
    incarnations: dict[int, Any] = field(default_factory=dict)  # killed agent → its estimate's inc then
    # Until it reconverged: the largest distance seen, and the distance and agents not alive at the last poll.
    distance_max: float | None = None
    distance_last: float | None = None
    not_alive_last: list[int] = field(default_factory=list)
    old_estimate_last: list[int] = field(default_factory=list)  # killed agents still seen by their old estimate

    @property
    def recovered(self) -> bool:
        return self.reconverged_s is not None

    @property
    def recovery_s(self) -> float | None:
        """Seconds from the undoing to the team converged again."""
        if self.reconverged_s is None or self.undone_s is None:
            return None
        return self.reconverged_s - self.undone_s

    def to_dict(self) -> dict[str, Any]:
        e = self.episode
        return {"kind": e.kind, "agents": list(e.agents), "at": e.at, "undo_at": e.undo_at,
                "applied_s": self.applied_s, "undone_s": self.undone_s, "alive_s": self.alive_s,
                "reconverged_s": self.reconverged_s,
                "recovery_s": self.recovery_s, "seen": self.seen, "recovered": self.recovered,
                "distance_max": self.distance_max, "distance_last": self.distance_last,
                "not_alive_last": self.not_alive_last, "old_estimate_last": self.old_estimate_last}


def _counts(records: list[EpisodeRecord]) -> dict[str, Any]:
    """How many of ``records`` were applied and recovered, and their recovery seconds (median, max)."""
    seconds = [r.recovery_s for r in records if r.recovery_s is not None]
    return {"applied": len(records), "recovered": sum(r.recovered for r in records),
            "recovery_s": {"median": float(np.median(seconds)) if seconds else None,
                           "max": float(max(seconds)) if seconds else None}}


class RecoveryTracker:
    """Times every episode's recovery (an observer tick); ``holding()`` until ``duration_s`` after the
    team was first all alive."""

    def __init__(self, episodes: list[Episode], duration_s: float, tol: float,
                 progress: Callable[[dict[str, Any]], None] | None = None) -> None:
        self.records = [EpisodeRecord(e) for e in episodes]
        self.duration_s = duration_s
        self.tol = tol
        self.progress = progress
        self.runner: FaultRunner | None = None
        self.observer: Observer | None = None
        self.first_converged_s: float | None = None
        self._index = {(e.at, "apply"): k for k, e in enumerate(episodes)}
        self._index.update({(e.undo_at, "undo"): k for k, e in enumerate(episodes)})
        self._applied = 0
        self._current: int | None = None

    def attach(self, runner: FaultRunner) -> None:
        self.runner = runner

    def holding(self) -> bool:
        """True until the soak's time is over (the convergence verdict ends the run only then)."""
        observer = self.observer
        if observer is None or observer.first_all_alive_s is None:
            return True
        return observer.elapsed() < observer.first_all_alive_s + self.duration_s

    def _converged(self, observer: Observer, record: EpisodeRecord | None) -> bool:
        judge, distance = observer.judge, observer.distance
        if judge is None or distance is None or not distance < self.tol:
            return False
        if not set(judge.agents) <= observer.feed.alive_now():
            return False
        if record is None or record.episode.kind != "kill":
            return True
        return all(getattr(observer.estimates.get(a), "inc", None) != inc for a, inc in record.incarnations.items())

    def tick(self, observer: Observer) -> None:
        """Judge the poll just made (before this tick's faults act), then take in the faults applied."""
        self.observer = observer
        now = observer.elapsed()
        record = None if self._current is None else self.records[self._current]
        converged = self._converged(observer, record)
        if self.first_converged_s is None and converged and observer.first_all_alive_s is not None:
            self.first_converged_s = now
        if record is not None and record.reconverged_s is None:
            self._watch(record, observer, now)
            if not converged:
                record.seen = True
            elif record.undone_s is not None:
                record.reconverged_s = now
        if self.runner is not None:
            for entry in self.runner.applied[self._applied:]:
                self._take(entry, observer)
            self._applied = len(self.runner.applied)

    @staticmethod
    def _watch(record: EpisodeRecord, observer: Observer, now: float) -> None:
        """Note the distance and who is not alive at this poll (what a failed recovery is left with)."""
        distance = observer.distance
        if distance is not None:
            record.distance_last = distance
            record.distance_max = distance if record.distance_max is None else max(record.distance_max, distance)
        agents = observer.judge.agents if observer.judge is not None else []
        record.not_alive_last = sorted(set(agents) - observer.feed.alive_now())
        if record.undone_s is not None and record.alive_s is None and agents and not record.not_alive_last:
            record.alive_s = now
        record.old_estimate_last = [a for a, inc in record.incarnations.items()
                                    if getattr(observer.estimates.get(a), "inc", None) == inc]

    def _take(self, entry: dict[str, Any], observer: Observer) -> None:
        undo = entry["action"] in UNDO_ACTIONS
        k = self._index[(entry["at"], "undo" if undo else "apply")]
        record = self.records[k]
        if undo:
            record.undone_s = entry["t"]
            return
        if record.applied_s is None:
            self._close()
            record.applied_s = entry["t"]
            self._current = k
        if entry["action"] == "kill":
            record.incarnations[entry["agent"]] = getattr(observer.estimates.get(entry["agent"]), "inc", None)

    def _close(self) -> None:
        """The current episode's window is over: report it."""
        if self._current is not None and self.progress is not None:
            row = self.records[self._current].to_dict()
            self.progress({"episode": self._current, **{k: row[k] for k in ("kind", "agents", "seen", "recovered",
                                                                            "recovery_s")}})

    def finish(self) -> None:
        """The run is over: close the last episode's window."""
        self._close()
        self._current = None

    def summary(self) -> dict[str, Any]:
        """Faults applied by kind, how many recovered, the recovery seconds (median, max) overall and by kind,
        and the episodes not recovered, not seen or never applied."""
        applied = [r for r in self.records if r.applied_s is not None]
        by_kind = {kind: _counts([r for r in applied if r.episode.kind == kind]) for kind in ("kill", "stop", "router")}
        numbered = list(enumerate(self.records))
        return {
            "episodes": len(self.records), **_counts(applied),
            "agent_faults": sum(len(r.episode.agents) for r in applied),
            "all_recovered": len(applied) == len(self.records) and all(r.recovered for r in applied),
            "by_kind": by_kind,
            "not_recovered": [k for k, r in numbered if r.applied_s is not None and not r.recovered],
            "not_seen": [k for k, r in numbered if r.applied_s is not None and not r.seen],
            "not_applied": [k for k, r in numbered if r.applied_s is None],
            "first_converged_s": self.first_converged_s,
        }
