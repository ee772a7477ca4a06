"""``ForkedChild.wait(timeout)`` keeps to the wall-clock timeout when its polls run late (a loaded
host), as ``Popen.wait`` does: ``spawn``'s grace period before SIGKILL must not stretch with the load."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import pytest

from swarmpose.tools.launch.zygote import POLL_S, ForkedChild

LATE_POLL_S = 0.25  # each poll of the exit event returns this late: 5 × the poll period


class _LateEvent(threading.Event):
    def wait(self, timeout: float | None = None) -> bool:
        time.sleep(LATE_POLL_S)
        return self.is_set()


class _LiveZygote:
    """The zygote as the child sees it: alive, so the exit report is awaited (none comes here)."""

    def alive(self) -> bool:
        return True


def test_a_wait_with_late_polls_ends_at_its_timeout() -> None:
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        child = ForkedChild(sleeper.pid, _LiveZygote())  # type: ignore[arg-type]
        child._done = _LateEvent()
        timeout = 1.0
        started = time.monotonic()
        with pytest.raises(subprocess.TimeoutExpired):
            child.wait(timeout=timeout)
        took = time.monotonic() - started
        # counting polls instead of the clock would take timeout / POLL_S late polls: 5 s here
        assert timeout <= took < timeout + 4 * LATE_POLL_S, took
        assert timeout / POLL_S * LATE_POLL_S > 4 * timeout
    finally:
        sleeper.kill()
        sleeper.wait()
