"""Atomic file writing (:func:`swarmpose.files.write_atomically`): old or new, never a truncated mix."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import time

import pytest

from swarmpose.files import write_atomically
from tests.runtime_helpers import REPO


def test_text_and_bytes_replace_the_file_and_leave_no_temporary(tmp_path):
    path = tmp_path / "out.json"
    write_atomically(path, "first\n")
    write_atomically(path, b"second\n")
    assert path.read_bytes() == b"second\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


def test_secret_mode_and_symlink_target(tmp_path):
    secret = tmp_path / "key.pem"
    write_atomically(secret, "k", mode=0o600)
    assert stat.S_IMODE(secret.stat().st_mode) == 0o600
    real = tmp_path / "real.txt"
    real.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(real)
    write_atomically(link, "new", fsync=False)
    assert link.is_symlink() and real.read_text() == "new"


def test_a_device_is_written_in_place():
    write_atomically("/dev/null", "nothing")  # no temporary file in /dev, no rename over the device


def test_a_failed_write_keeps_the_old_file(tmp_path):
    path = tmp_path / "out.txt"
    path.write_text("old")
    with pytest.raises(TypeError):
        write_atomically(path, 42)  # type: ignore[arg-type]
    assert path.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


# A child that rewrites one large file with swarmpose's writer, alternating two versions (every
# byte of version v is v), until it is killed; it says "ready" once the first version is in place.
WRITER = """
import sys
from swarmpose.files import write_atomically
path, size = sys.argv[1], int(sys.argv[2])
blobs = [bytes([v]) * size for v in (1, 2)]
n = 0
while True:
    write_atomically(path, blobs[n % 2])
    if n == 0:
        print("ready", flush=True)
    n += 1
"""
SIZE = 32 << 20  # each write takes tens of milliseconds, so most kills land mid-write


def test_sigkill_mid_write_leaves_the_old_or_the_new_file(tmp_path):
    path = tmp_path / "big.bin"
    interrupted = 0
    for run in range(10):
        child = subprocess.Popen([sys.executable, "-c", WRITER, str(path), str(SIZE)], cwd=REPO,
                                 stdout=subprocess.PIPE, text=True)
        try:
            assert child.stdout is not None and child.stdout.readline() == "ready\n"
            time.sleep(0.05 + 0.023 * run)  # kill at different points of a write
        finally:
            child.send_signal(signal.SIGKILL)
            child.wait(10)
        data = path.read_bytes()
        assert len(data) == SIZE and data in (bytes([1]) * SIZE, bytes([2]) * SIZE)
        leftovers = list(tmp_path.glob(".big.bin.*.tmp"))  # what a kill mid-write leaves beside it
        interrupted += bool(leftovers)
        for leftover in leftovers:
            os.unlink(leftover)
    assert interrupted >= 3, f"only {interrupted} of 10 kills landed mid-write: the test proved little"
    print(f"\n{interrupted} of 10 kills landed mid-write; every time the file was whole")
