"""The project's lock manager: Prefect's LockManager protocol on lock files, stale locks removed."""

from __future__ import annotations

import asyncio
import json
import os
import pickle
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from prefect.locking.protocol import LockManager

from tasks.locking import StaleAwareLockManager

# Another process taking a lock: prints "waiting", then "held <seconds it waited>" once it holds
# it; releases it when told "release" on stdin (or never, when killed first).
_CHILD = """
import sys, time
from tasks.locking import StaleAwareLockManager
folder, key, holder = sys.argv[1:4]
mgr = StaleAwareLockManager(folder)
print("waiting", flush=True)
t0 = time.monotonic()
assert mgr.acquire_lock(key, holder)
print("held", round(time.monotonic() - t0, 3), flush=True)
if sys.stdin.readline().strip() == "release":
    mgr.release_lock(key, holder)
    print("released", flush=True)
"""


def _child(folder, key, holder) -> subprocess.Popen:
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return subprocess.Popen(
        [sys.executable, "-c", _CHILD, str(folder), key, holder],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        cwd=root,
        env={**os.environ, "PYTHONPATH": root},
    )


def _read_line(proc: subprocess.Popen, timeout: float = 60.0) -> str:
    """The child's next stdout line, failing the test if none comes within ``timeout`` s."""
    box: list[str] = []
    reader = threading.Thread(target=lambda: box.append(proc.stdout.readline()), daemon=True)
    reader.start()
    reader.join(timeout)
    assert box, f"no line from the child within {timeout} s"
    return box[0].strip()


def test_it_is_a_prefect_lock_manager_and_pickles(tmp_path):
    mgr = StaleAwareLockManager(tmp_path)
    assert isinstance(mgr, LockManager)
    copy = pickle.loads(pickle.dumps(mgr))
    assert copy.acquire_lock("k", "a") and mgr.is_lock_holder("k", "a")


def test_lock_file_records_holder_host_and_pid(tmp_path):
    mgr = StaleAwareLockManager(tmp_path)
    assert mgr.acquire_lock("k1", holder="run-1")
    doc = json.loads((tmp_path / "k1.lock").read_text())
    assert doc["holder"] == "run-1" and doc["host"] == socket.gethostname() and doc["pid"] == os.getpid()
    assert doc["expires"] is None
    assert mgr.is_locked("k1") and mgr.is_lock_holder("k1", "run-1") and not mgr.is_lock_holder("k1", "run-2")
    assert mgr.acquire_lock("k1", holder="run-1", acquire_timeout=0)  # re-entry by the holder
    mgr.release_lock("k1", "run-1")
    assert not (tmp_path / "k1.lock").exists() and not mgr.is_locked("k1")
    # a key that is no plain file name still gets one lock file of its own
    assert mgr.acquire_lock("a/b c", "run-1") and mgr.is_locked("a/b c") and not mgr.is_locked("a")


def test_two_threads_one_holds_the_other_waits_then_gets_it(tmp_path):
    mgr = StaleAwareLockManager(tmp_path)
    assert mgr.acquire_lock("key", "thread-a")
    got: list[float] = []
    t0 = time.monotonic()
    waiter = threading.Thread(target=lambda: got.append(mgr.acquire_lock("key", "thread-b")) or None)
    waiter.start()
    time.sleep(0.5)
    assert not got and mgr.is_lock_holder("key", "thread-a")
    released = time.monotonic()
    mgr.release_lock("key", "thread-a")
    waiter.join(5.0)
    assert got == [True] and mgr.is_lock_holder("key", "thread-b")
    assert time.monotonic() - t0 >= 0.5 and time.monotonic() - released < 2.0


def test_two_threads_racing_for_a_free_lock_one_wins(tmp_path):
    mgr = StaleAwareLockManager(tmp_path)
    barrier = threading.Barrier(8)
    won: list[str] = []

    def race(name: str) -> None:
        barrier.wait()
        if mgr.acquire_lock("key", name, acquire_timeout=0):
            won.append(name)

    threads = [threading.Thread(target=race, args=(f"t{i}",)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(won) == 1 and mgr.is_lock_holder("key", won[0])


def test_two_processes_one_holds_the_other_waits_then_gets_it(tmp_path):
    first = _child(tmp_path, "key", "proc-1")
    try:
        assert _read_line(first) == "waiting" and _read_line(first).startswith("held")
        second = _child(tmp_path, "key", "proc-2")
        try:
            assert _read_line(second) == "waiting"
            time.sleep(1.0)
            assert second.poll() is None
            mgr = StaleAwareLockManager(tmp_path)
            assert mgr.is_lock_holder("key", "proc-1") and not mgr.acquire_lock("key", "me", acquire_timeout=0)
            first.stdin.write("release\n")
            first.stdin.flush()
            assert _read_line(first) == "released"
            line = _read_line(second)
            assert line.startswith("held") and float(line.split()[1]) > 0.5  # it waited for the release
            assert mgr.is_lock_holder("key", "proc-2")
            second.stdin.write("release\n")
            second.stdin.flush()
            assert _read_line(second) == "released" and not mgr.is_locked("key")
        finally:
            second.kill()
            second.wait()
    finally:
        first.kill()
        first.wait()


@pytest.mark.parametrize("reaped", [True, False], ids=["reaped", "zombie"])
def test_a_holder_killed_with_sigkill_leaves_a_lock_taken_over_at_once(tmp_path, reaped):
    holder = _child(tmp_path, "key", "killed")
    assert _read_line(holder) == "waiting" and _read_line(holder).startswith("held")
    mgr = StaleAwareLockManager(tmp_path)
    assert mgr.is_locked("key") and not mgr.acquire_lock("key", "next", acquire_timeout=0)
    os.kill(holder.pid, signal.SIGKILL)
    if reaped:
        holder.wait()
    else:  # killed, not yet waited for by its parent
        while Path(f"/proc/{holder.pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
            time.sleep(0.01)
    assert (tmp_path / "key.lock").exists()
    t0 = time.monotonic()
    assert mgr.acquire_lock("key", "next", acquire_timeout=0)
    assert time.monotonic() - t0 < 0.5 and mgr.is_lock_holder("key", "next")
    holder.wait()


def test_a_pid_reused_by_a_later_process_is_not_the_holder(tmp_path):
    mgr = StaleAwareLockManager(tmp_path)
    doc = {"holder": "old", "host": socket.gethostname(), "pid": os.getpid(), "pid_start": "1", "expires": None}
    (tmp_path / "k.lock").write_text(json.dumps(doc))
    assert not mgr.is_locked("k") and not (tmp_path / "k.lock").exists()


def test_another_hosts_lock_is_never_judged_from_here(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    mgr = StaleAwareLockManager(tmp_path)
    (tmp_path / "k.lock").write_text(json.dumps({"holder": "far", "host": "elsewhere", "pid": dead.pid}))
    assert mgr.is_locked("k") and not mgr.acquire_lock("k", "me", acquire_timeout=0.2)
    # the same lock on this host: its holder is dead
    (tmp_path / "k.lock").write_text(json.dumps({"holder": "far", "host": socket.gethostname(), "pid": dead.pid}))
    assert mgr.acquire_lock("k", "me", acquire_timeout=0)


@pytest.mark.parametrize("content", [b"", b'{"holder": "cut", "host": "'], ids=["empty", "cut-off"])
def test_a_lock_file_cut_off_mid_write(tmp_path, content):
    mgr = StaleAwareLockManager(tmp_path, partial_grace_s=5.0)
    path = tmp_path / "k.lock"
    path.write_bytes(content)
    # just written: its writer may still be writing it, so it holds
    assert mgr.is_locked("k") and not mgr.acquire_lock("k", "me", acquire_timeout=0)
    assert not mgr.is_lock_holder("k", "me")
    with pytest.raises(ValueError, match="still writing"):
        mgr.release_lock("k", "me")
    # its writer was killed: after the grace period it is stale
    old = time.time() - 6.0
    os.utime(path, (old, old))
    assert mgr.acquire_lock("k", "me", acquire_timeout=0) and mgr.is_lock_holder("k", "me")


def test_a_non_holders_release_is_refused(tmp_path):
    mgr = StaleAwareLockManager(tmp_path)
    assert mgr.acquire_lock("k", "owner")
    with pytest.raises(ValueError, match="held by owner, not by intruder"):
        mgr.release_lock("k", "intruder")
    assert mgr.is_lock_holder("k", "owner")
    mgr.release_lock("k", "owner")
    mgr.release_lock("k", "owner")  # already released: a no-op
    mgr.release_lock("never-locked", "anyone")


def test_hold_timeout_expires(tmp_path):
    mgr = StaleAwareLockManager(tmp_path)
    assert mgr.acquire_lock("k", "short", hold_timeout=0.4)
    assert mgr.is_locked("k") and not mgr.acquire_lock("k", "next", acquire_timeout=0)
    assert not mgr.wait_for_lock("k", timeout=0.1)
    t0 = time.monotonic()
    assert mgr.wait_for_lock("k", timeout=5.0)
    assert 0.1 < time.monotonic() - t0 < 1.0
    assert not mgr.is_locked("k") and not mgr.is_lock_holder("k", "short")
    mgr.release_lock("k", "short")  # expired: releasing it is a no-op
    # a waiter gets an expiring lock once it expires; a renewal restarts the hold
    assert mgr.acquire_lock("k", "short", hold_timeout=0.4)
    time.sleep(0.25)
    assert mgr.acquire_lock("k", "short", hold_timeout=0.4, acquire_timeout=0)
    time.sleep(0.25)
    assert mgr.is_lock_holder("k", "short")
    t0 = time.monotonic()
    assert mgr.acquire_lock("k", "next", acquire_timeout=5.0)
    assert time.monotonic() - t0 > 0.05 and mgr.is_lock_holder("k", "next")


def test_acquire_timeout(tmp_path):
    mgr = StaleAwareLockManager(tmp_path)
    assert mgr.acquire_lock("k", "a")
    t0 = time.monotonic()
    assert not mgr.acquire_lock("k", "b", acquire_timeout=0.3)
    assert 0.3 <= time.monotonic() - t0 < 1.5


def test_async_acquire_and_wait(tmp_path):
    mgr = StaleAwareLockManager(tmp_path)

    async def main() -> list[bool]:
        assert await mgr.aacquire_lock("k", "a")
        waiting = asyncio.ensure_future(mgr.aacquire_lock("k", "b"))
        await asyncio.sleep(0.3)
        assert not waiting.done()  # waits without blocking the loop
        mgr.release_lock("k", "a")
        return [await asyncio.wait_for(waiting, 5.0), await mgr.await_for_lock("k", timeout=0.1)]

    assert asyncio.run(main()) == [True, False]
    assert mgr.is_lock_holder("k", "b")


def test_prefect_serializable_transaction_takes_and_releases_the_lock(tmp_path):
    from prefect.filesystems import LocalFileSystem
    from prefect.results import ResultStore
    from prefect.transactions import IsolationLevel, transaction

    mgr = StaleAwareLockManager(tmp_path / "locks")
    store = ResultStore(result_storage=LocalFileSystem(basepath=str(tmp_path / "results")), lock_manager=mgr)
    with transaction(key="abc123", store=store, isolation_level=IsolationLevel.SERIALIZABLE) as txn:
        assert mgr.is_locked("abc123")
        assert json.loads((tmp_path / "locks" / "abc123.lock").read_text())["pid"] == os.getpid()
        txn.stage({"value": 1})
    assert not mgr.is_locked("abc123")
    assert store.exists("abc123")
