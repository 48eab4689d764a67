"""The lock that lets one process at a time write a sweep member's folder."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time

import pytest

from sphframe.folderlock import FolderLock


def _acquire_in_thread(lock):
    got = threading.Event()
    t = threading.Thread(target=lambda: (lock.acquire(), got.set()), daemon=True)
    t.start()
    return t, got


def test_a_live_holder_keeps_a_second_process_waiting_until_it_releases(tmp_path):
    path = tmp_path / "m.lock"
    first = FolderLock(path, heartbeat_s=0.05, stale_s=0.3, poll_s=0.02)
    first.acquire()
    second = FolderLock(path, heartbeat_s=0.05, stale_s=0.3, poll_s=0.02)
    t, got = _acquire_in_thread(second)
    # three stale periods: the heartbeat keeps the lock alive, so the second keeps waiting
    assert not got.wait(0.9)
    assert first.holder()["pid"] == os.getpid()
    first.release()
    assert got.wait(2.0)
    t.join(2.0)
    assert second.waited_s >= 0.9
    second.release()
    assert not path.exists()


def test_a_lock_left_by_a_dead_process_on_this_host_is_taken_at_once(tmp_path):
    import socket

    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    path = tmp_path / "m.lock"
    path.write_text(json.dumps({"host": socket.gethostname(), "pid": int(gone.stdout),
                                "since": 0.0}))
    lock = FolderLock(path, stale_s=60.0, poll_s=0.02)
    t0 = time.monotonic()
    lock.acquire()
    assert time.monotonic() - t0 < 1.0   # not the 60-s stale wait
    assert lock.holder()["pid"] == os.getpid()
    lock.release()


def test_a_silent_lock_from_another_host_is_taken_after_stale_s_and_not_before(tmp_path):
    path = tmp_path / "m.lock"
    # pid 1 lives here, but on "elsewhere" it means nothing: only the heartbeat counts
    path.write_text(json.dumps({"host": "elsewhere.invalid", "pid": 1, "since": 0.0}))
    lock = FolderLock(path, heartbeat_s=0.05, stale_s=0.4, poll_s=0.02)
    t0 = time.monotonic()
    lock.acquire()
    waited = time.monotonic() - t0
    assert 0.4 <= waited < 1.5
    assert lock.holder()["host"] != "elsewhere.invalid"
    lock.release()


def test_only_the_holder_removes_the_lock(tmp_path):
    path = tmp_path / "m.lock"
    lock = FolderLock(path, heartbeat_s=0.05, stale_s=0.3)
    lock.acquire()
    other = {"host": "elsewhere.invalid", "pid": 1, "since": 0.0}
    path.write_text(json.dumps(other))   # taken over while we were partitioned away
    lock.release()
    assert json.loads(path.read_text()) == other


def test_the_heartbeat_must_be_shorter_than_the_stale_time(tmp_path):
    with pytest.raises(ValueError, match="heartbeat_s"):
        FolderLock(tmp_path / "m.lock", heartbeat_s=5.0, stale_s=5.0)
