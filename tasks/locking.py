"""File locks for SERIALIZABLE cache isolation, behind Prefect's public ``LockManager`` protocol.

Two runs of the same cache key at once: the first takes the key's lock and computes, the
second waits on the lock and then finds the committed record (state ``Cached``). Prefect's own
``FileSystemLockManager`` would wait forever on the lock of a run killed with ``kill -9``; this
one records who holds each lock and judges a lock *stale* (removed, never waited on) when

* its holder process on this host is dead (or its pid now belongs to a later process),
* its hold timeout has passed, or
* the file cannot be read as a lock (cut off between creation and write) and is older than
  ``partial_grace_s``.

One file per key, ``<lock_files_directory>/<key>.lock``, created with ``O_CREAT | O_EXCL`` (so
exactly one actor creates it) and holding one JSON object::

    {"holder": "<Prefect's holder id>", "host": "<hostname>", "pid": 1234,
     "pid_start": "<the holder process's start time in clock ticks, Linux>",
     "acquired": 1700000000.0, "expires": 1700000060.0 | null}

Every removal (release, stale or expired lock) happens under an ``flock`` on
``<lock_files_directory>/.guard`` after re-reading the file, so a lock judged stale by two
waiters is removed once and a fresh lock taken meanwhile is never removed by mistake. The
manager keeps no state between calls: one instance may be shared by threads, and it pickles.
Locks are local to one machine's file system (a shared store across machines needs a lock
service, e.g. Prefect's Redis lock manager).
"""

from __future__ import annotations

import asyncio
import contextlib
import fcntl
import hashlib
import json
import os
import re
import socket
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from prefect.logging import get_logger

logger = get_logger("gen2real.locks")

_SAFE_KEY = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,200}")


@dataclass(frozen=True)
class LockInfo:
    """What a lock file says about its holder.

    Attributes:
        holder: Prefect's id for the holder (one per transaction).
        host: hostname of the holder's machine.
        pid: the holder's process id on ``host``.
        pid_start: the holder process's start time (``/proc/<pid>/stat`` field 22, clock ticks
            since boot), so that a pid reused by a later process is not taken for the holder.
        acquired: when the lock was taken, seconds since the epoch.
        expires: when the hold timeout ends, seconds since the epoch; ``None``: held until released.
    """

    holder: str
    host: str | None = None
    pid: int | None = None
    pid_start: str | None = None
    acquired: float | None = None
    expires: float | None = None

    @classmethod
    def parse(cls, blob: bytes) -> LockInfo:
        """A lock file's content; ``ValueError`` when it is not a complete lock record."""
        doc = json.loads(blob)
        if not isinstance(doc, dict) or not isinstance(doc.get("holder"), str):
            raise ValueError("not a lock record")
        expires = doc.get("expires")
        if expires is None and doc.get("expiration"):  # written by Prefect's FileSystemLockManager
            expires = datetime.fromisoformat(str(doc["expiration"])).timestamp()
        pid = doc.get("pid")
        return cls(
            holder=doc["holder"],
            host=doc.get("host"),
            pid=pid if isinstance(pid, int) else None,
            pid_start=doc.get("pid_start"),
            acquired=doc.get("acquired"),
            expires=float(expires) if expires is not None else None,
        )


class StaleAwareLockManager:
    """Prefect ``LockManager`` on lock files; stale locks of dead or expired holders are removed.

    Args:
        lock_files_directory: folder of the lock files (created on first use).
        poll_s: seconds between checks while waiting for a lock held by someone else.
        partial_grace_s: an unreadable lock file (its writer was killed between creating and
            writing it) counts as held for this many seconds after its last modification,
            then as stale.
    """

    def __init__(self, lock_files_directory: Path | str, poll_s: float = 0.05, partial_grace_s: float = 10.0) -> None:
        self.lock_files_directory = Path(lock_files_directory).expanduser().resolve()
        self.poll_s = float(poll_s)
        self.partial_grace_s = float(partial_grace_s)

    # -- Prefect's LockManager protocol ---------------------------------------------------------
    def acquire_lock(
        self, key: str, holder: str, acquire_timeout: float | None = None, hold_timeout: float | None = None
    ) -> bool:
        """Take ``key``'s lock for ``holder``; re-acquiring a held lock renews its hold timeout.

        Args:
            key: the cache key (any string; unsafe file names are hashed).
            holder: the holder's id.
            acquire_timeout: seconds to wait for another holder's lock; ``0``: try once;
                ``None``: wait until it is released or becomes stale.
            hold_timeout: seconds after which the lock expires; ``None``: held until released.

        Returns:
            True if ``holder`` now holds the lock, False if ``acquire_timeout`` passed first.
        """
        deadline = None if acquire_timeout is None else time.monotonic() + acquire_timeout
        t0 = time.monotonic()
        while (done := self._attempt(key, holder, hold_timeout, deadline)) is None:
            if t0 is not None:  # say once whom this run waits for: another run computes the same stage
                self._log_wait(key)
                t0_wait, t0 = t0, None
            time.sleep(self.poll_s)
        if t0 is None and done:
            logger.info("took the cache lock %s after waiting %.1f s", key[:12], time.monotonic() - t0_wait)
        return done

    def _log_wait(self, key: str) -> None:
        info = self._read(self._path(key))
        who = f"pid {info.pid} on {info.host}" if isinstance(info, LockInfo) else "another run"
        logger.info(
            "waiting for the cache lock %s: %s computes this stage; its result is used when it is done", key[:12], who
        )

    async def aacquire_lock(
        self, key: str, holder: str, acquire_timeout: float | None = None, hold_timeout: float | None = None
    ) -> bool:
        """:meth:`acquire_lock`, waiting without blocking the event loop."""
        deadline = None if acquire_timeout is None else time.monotonic() + acquire_timeout
        while (done := self._attempt(key, holder, hold_timeout, deadline)) is None:
            await asyncio.sleep(self.poll_s)
        return done

    def _attempt(self, key: str, holder: str, hold_timeout: float | None, deadline: float | None) -> bool | None:
        """One try of an acquire loop: True, taken; False, ``deadline`` (monotonic s) passed; None, wait."""
        if self._try_acquire(key, holder, hold_timeout):
            return True
        if deadline is not None and time.monotonic() >= deadline:
            return False
        return None

    def release_lock(self, key: str, holder: str) -> None:
        """Release ``holder``'s lock on ``key``; a no-op if the lock is gone, expired or stale.

        Raises:
            ValueError: if another holder's live lock is on ``key``.
        """
        path = self._path(key)
        with self._guard():
            info = self._read(path)
            if info is None:
                return
            if isinstance(info, LockInfo) and info.holder == holder:
                path.unlink(missing_ok=True)
                return
            if self._stale_reason(path, info) is not None:
                path.unlink(missing_ok=True)
                return
        other = info.holder if isinstance(info, LockInfo) else "a holder still writing its lock file"
        raise ValueError(f"lock {key[:16]} is held by {other}, not by {holder}: only its holder can release it")

    def is_locked(self, key: str) -> bool:
        """Whether a live lock is on ``key`` (a stale one is removed and does not count)."""
        return self._live(key) is not None

    def is_lock_holder(self, key: str, holder: str) -> bool:
        """Whether ``holder`` holds a live lock on ``key``."""
        info = self._live(key)
        return isinstance(info, LockInfo) and info.holder == holder

    def wait_for_lock(self, key: str, timeout: float | None = None) -> bool:
        """Wait until ``key`` is free (released, or its lock stale); False if ``timeout`` s passed first."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.is_locked(key):
            if deadline is not None and time.monotonic() >= deadline:
                return False
            time.sleep(self.poll_s)
        return True

    async def await_for_lock(self, key: str, timeout: float | None = None) -> bool:
        """:meth:`wait_for_lock` without blocking the event loop."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.is_locked(key):
            if deadline is not None and time.monotonic() >= deadline:
                return False
            await asyncio.sleep(self.poll_s)
        return True

    # -- internals ------------------------------------------------------------------------------
    def _path(self, key: str) -> Path:
        name = key if _SAFE_KEY.fullmatch(key) else hashlib.sha256(key.encode()).hexdigest()
        return self.lock_files_directory / f"{name}.lock"

    @contextlib.contextmanager
    def _guard(self) -> Iterator[None]:
        """Serialise removals (and renewals) of lock files between threads and processes."""
        self.lock_files_directory.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.lock_files_directory / ".guard", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            os.close(fd)  # closing the descriptor releases the flock

    def _record(self, holder: str, hold_timeout: float | None) -> bytes:
        now = time.time()
        pid = os.getpid()
        doc = {
            "holder": holder,
            "host": socket.gethostname(),
            "pid": pid,
            "pid_start": _process_start(pid),
            "acquired": now,
            "expires": None if hold_timeout is None else now + hold_timeout,
        }
        return json.dumps(doc).encode()

    def _try_acquire(self, key: str, holder: str, hold_timeout: float | None) -> bool:
        """One attempt: create the lock file, renew our own lock, or clear a stale one and retry."""
        path = self._path(key)
        self.lock_files_directory.mkdir(parents=True, exist_ok=True)
        for _ in range(3):  # a stale lock cleared: try again at once
            try:
                fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                pass
            else:
                try:
                    os.write(fd, self._record(holder, hold_timeout))  # one small write: seen whole or empty
                    os.fsync(fd)
                finally:
                    os.close(fd)
                return True
            with self._guard():
                info = self._read(path)
                if info is None:
                    continue  # released meanwhile
                reason = self._stale_reason(path, info)
                if reason is not None:
                    path.unlink(missing_ok=True)
                    logger.warning("removed the stale cache lock %s: %s", key[:12], reason)
                    continue
                if isinstance(info, LockInfo) and info.holder == holder:  # re-entry renews the hold
                    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
                    tmp.write_bytes(self._record(holder, hold_timeout))
                    os.replace(tmp, path)
                    return True
                return False
        return False

    def _read(self, path: Path) -> LockInfo | bytes | None:
        """The lock file's record, its raw bytes when they are not a complete record, or None."""
        try:
            blob = path.read_bytes()
        except FileNotFoundError:
            return None
        try:
            return LockInfo.parse(blob)
        except (ValueError, TypeError, OverflowError):
            return blob

    def _stale_reason(self, path: Path, info: LockInfo | bytes) -> str | None:
        """Why the lock in ``path`` no longer holds (``None``: it holds)."""
        if not isinstance(info, LockInfo):
            try:
                age = time.time() - path.stat().st_mtime
            except FileNotFoundError:
                return "gone"
            return f"unreadable for {age:.0f} s" if age > self.partial_grace_s else None
        if info.expires is not None and time.time() >= info.expires:
            return "its hold timeout passed"
        if info.pid is not None and info.host == socket.gethostname() and not _alive(info.pid, info.pid_start):
            return f"its holder process {info.pid} is dead"
        return None

    def _live(self, key: str) -> LockInfo | bytes | None:
        """The live lock on ``key`` (raw bytes: being written), removing a stale one."""
        path = self._path(key)
        # a stale lock is re-read under the guard before it goes: the same stale lock, not a
        # fresh one taken meanwhile
        for guard in (contextlib.nullcontext, self._guard):
            with guard():
                info = self._read(path)
                if info is None:
                    return None
                reason = self._stale_reason(path, info)
                if reason is None:
                    return info
                if guard is not contextlib.nullcontext:
                    path.unlink(missing_ok=True)
        logger.warning("removed the stale cache lock %s: %s", key[:12], reason)
        return None


def _proc_stat(pid: int) -> list[str] | None:
    """Fields 3.. of ``/proc/<pid>/stat`` (state first), or None where there is no such file."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()  # the command name before ")" may contain spaces


def _process_start(pid: int) -> str | None:
    """The start time of process ``pid`` in clock ticks since boot (Linux), or None."""
    fields = _proc_stat(pid)
    return fields[19] if fields else None  # field 22


def _alive(pid: int, start: str | None = None) -> bool:
    """Whether process ``pid`` runs: not gone, not a zombie and, given its recorded start time,
    still the same process (not a later one that reuses the pid)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: it exists
        pass
    fields = _proc_stat(pid)
    if fields is None:  # gone since the signal test, or no /proc (not Linux): then that test is all
        return not Path("/proc/self/stat").exists()
    if fields[0] in ("Z", "X"):  # killed, not yet reaped by its parent
        return False
    return start is None or fields[19] == start
