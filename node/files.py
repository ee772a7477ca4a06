"""Files written whole or not at all: :func:`write_atomically`.

Every report and exported file swarmpose writes (observer and benchmark JSON, scenarios, per-agent
files, g2o, TUM and KITTI exports, PNG figures, deployment plans, agent state files) goes through
this one function (a ROS 2 bag is the exception: it is streamed during the run, and MCAP's chunked
layout lets ``mcap recover`` read what a killed run left). It writes a temporary file in the
target's own directory, flushes it (and, unless told otherwise, fsyncs it), then renames it over
the target with :func:`os.replace`, which POSIX makes atomic within a file system. So a process
killed mid-write (SIGKILL, a crash, Ctrl-C) leaves either the old file or the new one, never a
truncated mix; at worst a hidden ``.<name>.<pid>.<random>.tmp`` file is left beside it. A symbolic
link is followed (the file it names is replaced, the link stays); a target that exists but is no
regular file (``/dev/stdout``, a FIFO) is written in place, since nothing could be renamed over it.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path


def write_atomically(path: str | Path, data: str | bytes, mode: int = 0o666, fsync: bool = True) -> None:
    """Replace ``path`` by ``data`` (text is written as UTF-8) in one step.

    ``mode`` is the new file's permission bits before the umask (``0o600`` for secrets; the
    temporary file has them from its creation, so a secret is never readable by others, not
    even briefly).  ``fsync`` forces the data to the disk before the rename and the rename to
    the disk after it (a power loss then also keeps old-or-new); without it the file is
    only as durable as the OS page cache, which survives the process but not the machine.
    """
    target = Path(os.path.realpath(path))
    payload = data.encode() if isinstance(data, str) else data
    if target.exists() and not target.is_file():
        with open(target, "wb") as stream:
            stream.write(payload)
        return
    temp = target.with_name(f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    fd = os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
    try:
        with os.fdopen(fd, "wb") as out:
            out.write(payload)
            out.flush()
            if fsync:
                os.fsync(out.fileno())
        os.replace(temp, target)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise
    if fsync:
        _fsync_directory(target.parent)


def _fsync_directory(directory: Path) -> None:
    """Make a rename in ``directory`` durable (where the platform lets a directory be opened)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
