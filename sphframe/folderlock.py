"""One writer per folder: an advisory lock file beside it, kept alive by a heartbeat.

A sweep's member may be started twice at once: Dask reruns a task whose worker it believes
lost (a network partition, not only a dead process), and two users may start the same sweep
in one folder. Both would write the member's checkpoints and records over each other. A
:class:`FolderLock` lets one in at a time; the other waits, and then finds the member
completed (and reuses it) or unfinished (and resumes it).

The lock is a small JSON file (``{"host", "pid", "since"}``) that its holder touches every
``heartbeat_s`` seconds. A waiting process takes it over when

* its holder ran on this host and that process is gone (a SIGKILLed worker: at once), or
* the file's modification time has not moved for ``stale_s`` seconds of the waiter's own
  clock (a holder on another host that died: its heartbeat stopped). Watching the
  modification time change, rather than comparing it with the local clock, keeps this right
  when the hosts' clocks and the file server's disagree.

It works on a local disk and on NFS (``O_EXCL`` creation is atomic there since NFSv3).
"""
from __future__ import annotations

import json
import os
import socket
import threading
import time
from pathlib import Path

HEARTBEAT_S = 10.0
STALE_S = 60.0


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:   # someone else's process: it exists
        return True
    return True


class FolderLock:
    """Hold ``path`` (a lock file; conventionally ``<folder>.lock`` beside the folder) while
    the ``with`` block runs; wait while another live process holds it.

    ``heartbeat_s`` (s) is how often the holder touches the file; ``stale_s`` (s) how long a
    waiter watches an unchanging file before it takes the lock over; ``poll_s`` (s) how
    often a waiter looks. ``waited_s`` is the time the last :meth:`acquire` waited."""

    def __init__(self, path, *, heartbeat_s: float = HEARTBEAT_S, stale_s: float = STALE_S,
                 poll_s: float = 1.0):
        if not 0 < heartbeat_s < stale_s:
            raise ValueError(f"heartbeat_s {heartbeat_s} must be > 0 and below stale_s "
                             f"{stale_s}")
        self.path = Path(path)
        self.heartbeat_s, self.stale_s, self.poll_s = heartbeat_s, stale_s, poll_s
        self.waited_s = 0.0
        self._me = {"host": socket.gethostname(), "pid": os.getpid()}
        self._stop = threading.Event()
        self._beat: threading.Thread | None = None

    def holder(self) -> dict | None:
        """The holder's ``{"host", "pid", "since"}``, or None (no lock, or one being
        written)."""
        try:
            return json.loads(self.path.read_text())
        except (OSError, ValueError):
            return None

    def acquire(self) -> None:
        """Take the lock, waiting while a live holder keeps it."""
        t0 = time.monotonic()
        seen = None          # (mtime_ns, when we first saw it) of the holder's file
        while True:
            if self._create():
                break
            try:
                mtime = self.path.stat().st_mtime_ns
            except FileNotFoundError:
                continue     # released between our try and our look
            now = time.monotonic()
            if seen is None or seen[0] != mtime:
                seen = (mtime, now)
            info = self.holder()
            dead_here = (info is not None and info.get("host") == self._me["host"]
                         and isinstance(info.get("pid"), int) and not _alive(info["pid"]))
            if dead_here or now - seen[1] >= self.stale_s:
                self._break(mtime)
                seen = None
                continue
            time.sleep(self.poll_s)
        self.waited_s = time.monotonic() - t0
        self._stop.clear()
        self._beat = threading.Thread(target=self._heartbeat, daemon=True,
                                      name=f"lock heartbeat {self.path.name}")
        self._beat.start()

    def release(self) -> None:
        """Stop the heartbeat and remove the lock if it is still ours."""
        self._stop.set()
        if self._beat is not None:
            self._beat.join()
            self._beat = None
        info = self.holder()
        if info is not None and all(info.get(k) == v for k, v in self._me.items()):
            self.path.unlink(missing_ok=True)

    def __enter__(self) -> FolderLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def _create(self) -> bool:
        try:
            fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        with os.fdopen(fd, "w") as f:
            json.dump({**self._me, "since": time.time()}, f)
            f.flush()
            os.fsync(f.fileno())
        return True

    def _break(self, mtime_ns: int) -> None:
        # Rename the stale file away rather than unlinking it, and only if it is still the
        # file we judged stale: two waiters breaking it at once must not remove the lock
        # the quicker one has just created. A window of one stat remains.
        aside = self.path.with_name(f"{self.path.name}.stale-{os.getpid()}-{time.time_ns()}")
        try:
            if self.path.stat().st_mtime_ns != mtime_ns:
                return
            os.rename(self.path, aside)
        except FileNotFoundError:
            return
        aside.unlink(missing_ok=True)

    def _heartbeat(self) -> None:
        while not self._stop.wait(self.heartbeat_s):
            try:
                os.utime(self.path)
            except OSError:   # taken over after all: nothing left to keep alive
                return
