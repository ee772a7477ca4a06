"""An agent's state on disk (``--state-dir DIR``): nothing lost when every process restarts.

With ``--state-dir`` an agent keeps ``DIR/agent-<id>.json`` up to date: rewritten after every
iteration, before the iteration's state is published (so no neighbour can hold a newer state of
this agent than its file), through :func:`swarmpose.files.write_atomically` — a whole file or
the previous one, never a torn one.  It is fsynced at most every :data:`FSYNC_PERIOD_S` and at
a clean shutdown: a killed process loses nothing the OS page cache already has (so the file is
within one iteration of the last publication), a machine crash at most the last second.

The file (JSON, format :data:`FORMAT`)::

    {"format": "swarmpose-agent-state/1", "fingerprint": sha256 hex, "agent": id, "inc": int,
     "k": int, "stamp": float, "state": base64 of the state message, "estimate": base64 of the
     ``estimate`` reply or null, "counters": {"received", "bytes", "dropped", "injected_loss"}}

The fingerprint is the SHA-256 of the estimator's kind and its ``meas`` reply (the agent's own
measurements and settings), so a file from another team, another agent's data or other
settings is refused, as is another format: the agent exits with one line naming the file and
the reason rather than resume someone else's state (move the file away to start afresh).
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarmpose.errors import SwarmposeError
from swarmpose.files import write_atomically
from swarmpose.runtime import wire
from swarmpose.runtime.neighbours import Decoder

FORMAT = "swarmpose-agent-state/1"
FSYNC_PERIOD_S = 1.0
MAX_FILE_BYTES = 1 << 26


def state_path(directory: str | Path, agent: int) -> Path:
    """Where agent ``agent`` keeps its state in ``directory``."""
    return Path(directory) / f"agent-{agent}.json"


def fingerprint(kind: str, meas_payload: bytes) -> str:
    """SHA-256 (hex) of the estimator's kind and the agent's ``meas`` reply."""
    return hashlib.sha256(kind.encode() + b"\0" + meas_payload).hexdigest()


@dataclass(frozen=True)
class Saved:
    """A state file's contents: the decoded state message (for the newest-wins rule), what the
    estimator resumes from (the ``estimate`` reply where there is one: all own poses), counters."""

    state: Any
    restore: Any
    counters: dict[str, Any]


def load_state(path: Path, agent: int, expected: str, decode: Decoder) -> Saved | None:
    """The agent's saved state, None when there is no file; a :class:`SwarmposeError` naming the
    file and the reason when it is not this agent's (another format, agent, team or settings)."""
    if not path.exists():
        return None
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SwarmposeError(f"{path}: cannot read the agent state file: {exc.strerror}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise SwarmposeError(f"{path}: {len(raw)} bytes, more than an agent state file holds")
    try:
        doc = json.loads(raw)
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise SwarmposeError(f"{path}: not an agent state file (not JSON)") from None
    if not isinstance(doc, dict):
        raise SwarmposeError(f"{path}: not an agent state file (not a JSON object)")
    if doc.get("format") != FORMAT:
        raise SwarmposeError(f"{path}: format {doc.get('format')!r}, this agent reads {FORMAT!r} "
                             f"(move the file away to start afresh)")
    if doc.get("agent") != agent or not wire.is_int(doc.get("agent")):
        raise SwarmposeError(f"{path}: written by agent {doc.get('agent')!r}, this is agent {agent}")
    if doc.get("fingerprint") != expected:
        raise SwarmposeError(f"{path}: written for other measurements or settings than this agent's "
                             f"(fingerprint differs: another team or scenario?)")
    state = _message(path, doc, "state", agent, decode)
    restore = _message(path, doc, "estimate", agent, decode) if doc.get("estimate") is not None else state
    counters = doc.get("counters")
    if not isinstance(counters, dict):
        raise SwarmposeError(f"{path}: field 'counters': not an object")
    return Saved(state, restore, counters)


def _message(path: Path, doc: dict[str, Any], key: str, agent: int, decode: Decoder) -> Any:
    value = doc.get(key)
    if not isinstance(value, str):
        raise SwarmposeError(f"{path}: field {key!r}: not a base64 string")
    try:
        payload = base64.b64decode(value, validate=True)
    except (binascii.Error, ValueError):
        raise SwarmposeError(f"{path}: field {key!r}: not valid base64") from None
    msg = decode(payload, agent)
    if isinstance(msg, wire.Rejected):
        raise SwarmposeError(f"{path}: field {key!r}: the message does not decode ({msg.reason})")
    return msg


class StateStore:
    """Keeps one agent's state file current (module doc): :meth:`save` after every iteration,
    :meth:`close` at shutdown."""

    def __init__(self, path: Path, agent: int, digest: str, clock: Callable[[], float] = time.monotonic) -> None:
        self.path = path
        self.agent = agent
        self.fingerprint = digest
        self.clock = clock
        self._last_fsync = -float("inf")
        self._last: dict[str, Any] | None = None
        path.parent.mkdir(parents=True, exist_ok=True)

    def save(self, inc: int, k: int, stamp: float, state: bytes, estimate: bytes | None,
             counters: dict[str, Any]) -> None:
        """Replace the file by this iteration's state (fsynced if the last fsync is a period old)."""
        self._last = {"format": FORMAT, "fingerprint": self.fingerprint, "agent": self.agent, "inc": inc, "k": k,
                      "stamp": stamp, "state": base64.b64encode(state).decode(),
                      "estimate": None if estimate is None else base64.b64encode(estimate).decode(),
                      "counters": counters}
        now = self.clock()
        durable = now - self._last_fsync >= FSYNC_PERIOD_S
        write_atomically(self.path, json.dumps(self._last, separators=(",", ":")), fsync=durable)
        if durable:
            self._last_fsync = now

    def close(self) -> None:
        """Make the last saved state durable (a clean shutdown)."""
        if self._last is not None:
            write_atomically(self.path, json.dumps(self._last, separators=(",", ":")), fsync=True)
