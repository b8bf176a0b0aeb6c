"""One writer per run directory: an exclusive lock held for the whole run.

``RUN_DIR/.lock`` is locked with ``flock`` (released by the kernel when the
holder exits, however it exits) and holds the holder's pid, host and start
time, so a refusal can name it. A lock file whose holder is gone is taken
over with a message saying whose it was.
"""

from __future__ import annotations

import errno
import fcntl
import json
import logging
import os
import socket
from pathlib import Path

from . import provenance
from .scene import SceneError

log = logging.getLogger("telesph")
LOCK_NAME = ".lock"


class RunLock:
    """The exclusive lock of one run directory; :meth:`release` (or exit) frees it."""

    def __init__(self, out: Path):
        self.path = Path(out) / LOCK_NAME
        self._fd: int | None = None

    def acquire(self) -> RunLock:
        """Take the lock or raise SceneError naming the holder."""
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as err:
                if err.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                    # a file system without locks: run, but say the guard is off
                    log.warning("%s cannot be locked (%s): running without the one-writer "
                                "guard", self.path, err.strerror or err)
                    break
                holder = _describe(_read(fd))
                os.close(fd)
                raise SceneError("--out", str(self.path.parent), f"in use by {holder}: one "
                                 "run writes a run directory at a time; wait for it to end "
                                 "or choose another --out") from None
            try:  # the holder we waited on may have removed the file: lock the one there now
                if os.fstat(fd).st_ino == os.stat(self.path).st_ino:
                    break
            except FileNotFoundError:
                pass
            os.close(fd)
        left = _read(fd)
        if left:
            log.warning("%s: taking over the lock left by %s, which is no longer running",
                        self.path.parent, _describe(left))
        me = {"pid": os.getpid(), "host": socket.gethostname(), "since": provenance.utc_now()}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(me) + "\n").encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        """Free the lock and remove the file (nothing happens when not held)."""
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)
        finally:
            os.close(self._fd)  # closing releases the flock
            self._fd = None

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _read(fd: int) -> dict:
    try:
        data = os.pread(fd, 4096, 0)
        return json.loads(data.decode()) if data.strip() else {}
    except (OSError, ValueError):
        return {"pid": "?", "host": "?"}


def _describe(info: dict) -> str:
    if not info:
        return "another process"
    return (f"pid {info.get('pid')} on {info.get('host')}"
            + (f" since {info['since']}" if info.get("since") else ""))
