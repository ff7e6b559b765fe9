"""Worker processes that end with the process that started them.

The library fans work out to processes of its own: SB3's ``SubprocVecEnv`` environments
(:mod:`gen2real.control.train`) and the evaluation's trial ``Pool``
(:mod:`gen2real.control.evaluate`). Two things go wrong with them by default:

* ``kill -9`` of their owner leaves them running as orphans, reparented to init. Linux's
  ``prctl(PR_SET_PDEATHSIG)`` has the kernel signal a process when its parent dies; it is set at
  the worker's start (it survives ``exec``), and a worker whose owner died before that exits
  at once. Where there is no ``prctl`` (not Linux), or the owner is not the worker's direct
  parent, a watchdog thread polls the owner instead.
* Ctrl-C sends SIGINT to the terminal's whole foreground process group, workers included: a
  worker interrupted mid-trial dies with a traceback and can leave its pool waiting forever
  for a result. Workers ignore SIGINT; their owner gets the ``KeyboardInterrupt`` and ends them
  (``Pool.terminate``, ``VecEnv.close``).

Call :func:`worker_start` first thing in every worker process, with the owner's pid taken in
the owner (``os.getpid()`` where the pool is made): as a ``Pool`` initializer, or by handing the
worker a :class:`WorkerFactory`, which runs it as soon as the worker unpickles it, before the
wrapped callable and the modules it needs are loaded (a worker killed while still importing
those notices its owner's death only once it runs :func:`worker_start`).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

#: ``PR_SET_PDEATHSIG`` from ``<linux/prctl.h>``
PR_SET_PDEATHSIG = 1


def set_parent_death_signal(sig: int = signal.SIGKILL) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent dies (Linux only).

    The parent is the *thread* that started this process: a worker started from a thread that
    ends before the worker does receives ``sig`` then.

    Returns:
        True where it was set; False where the platform has no ``prctl``.

    Raises:
        OSError: ``prctl`` exists but refused the call.
    """
    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"prctl(PR_SET_PDEATHSIG, {int(sig)}) failed: {os.strerror(err)}")
    return True


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (killed, not yet waited for)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: it exists
        return True
    try:
        with open(f"/proc/{pid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
    except OSError:  # no /proc: the signal test is all there is
        return True
    return state not in ("Z", "X")


def _watch_owner(owner_pid: int, poll_s: float) -> None:
    while process_alive(owner_pid):
        time.sleep(poll_s)
    os._exit(1)  # the owner is gone: nobody will read this worker's results


def die_with(owner_pid: int, sig: int = signal.SIGKILL, poll_s: float = 0.5) -> None:
    """End this process when process ``owner_pid`` dies.

    Args:
        owner_pid: the process this one works for (normally its parent).
        sig: the signal the kernel sends when the parent dies (default SIGKILL: a worker holds
            nothing that needs cleaning up).
        poll_s: seconds between checks of the watchdog thread, where one is needed.
    """
    armed = set_parent_death_signal(sig)
    if not process_alive(owner_pid):  # it died before the signal was armed
        os._exit(1)
    if not armed or os.getppid() != owner_pid:  # no prctl, or not our direct parent: watch it
        threading.Thread(target=_watch_owner, args=(owner_pid, poll_s), name="owner-watchdog", daemon=True).start()


def worker_start(owner_pid: int) -> None:
    """Set up a worker process of ``owner_pid``: it ignores SIGINT and dies with its owner.

    Use as a ``multiprocessing.Pool`` initializer (``initargs=(os.getpid(),)``) or call it first
    in a worker's entry point. Never call it in the owner itself.
    """
    if os.getpid() == owner_pid:
        raise RuntimeError("worker_start() runs in a worker process, not in its owner")
    with contextlib.suppress(ValueError):  # only the main thread may set handlers
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with(owner_pid)


class WorkerFactory:
    """A callable for a worker process of ``owner_pid``, e.g. an env factory for SB3's
    ``SubprocVecEnv``: unpickling it in the worker first runs :func:`worker_start`, then loads
    ``fn``; calling it calls ``fn``.

    Args:
        owner_pid: the process the worker works for (``os.getpid()`` where the workers are made).
        fn: what the worker calls.
    """

    def __init__(self, owner_pid: int, fn: Callable[..., Any]):
        self.owner_pid = owner_pid
        self.fn = fn

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.fn(*args, **kwargs)

    def __reduce__(self) -> tuple:
        # pickle calls _armed(owner_pid) before it unpickles the state, so before fn
        return (_armed, (self.owner_pid,), {"fn": self.fn})


def _armed(owner_pid: int) -> WorkerFactory:
    if os.getpid() != owner_pid:  # a copy in the owner itself has nothing to set up
        worker_start(owner_pid)
    factory = WorkerFactory.__new__(WorkerFactory)
    factory.owner_pid = owner_pid
    return factory
