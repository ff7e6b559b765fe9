"""How a ``gen2real run`` ends: Ctrl-C stops it within seconds, ``kill -9`` leaves no process behind.

Ctrl-C makes the terminal send SIGINT to its whole foreground process group. Left alone, that
reached Prefect's embedded server too (a child process Prefect starts in the CLI's group): it
shut down at once, the run's report of its interrupted stage failed (``ConnectError:
Connection refused``) and the process did not end (measured during ``evaluate``: still running
120 s after Ctrl-C, its queued events still addressed to the dead server). So
:func:`run_lifetime`

* starts the run's Prefect server itself, in a process group of its own (Ctrl-C does not reach
  it), the way Prefect's embedded server runs (``create_app(ephemeral=True)`` under uvicorn, on
  a socket this process binds, so there is no port race), and points the run at it
  (``PREFECT_API_URL``); it stops the server once the run's logs and events are sent, when the
  run ends for whatever reason. With ``PREFECT_API_URL`` already set (a started
  ``prefect server``), that server is used and left alone.

SIGTERM stays Prefect's: during a flow run its engine turns it into a crash (or, sent by a
runner, a cancellation) of the run; before and after, it ends the process, and the server and
workers follow their parent's death as after ``kill -9``. A stage whose clean-up fails after the
signal (the pipes of PPO's workers, killed by the same SIGTERM to the group) still ends the run:
``flows.per_object.interrupting`` finds the signal under the clean-up's error.

The library's worker processes ignore SIGINT and die with their owner
(:func:`gen2real.procs.worker_start`); on the ``KeyboardInterrupt`` the stage ends them
(``Pool.terminate``, ``VecEnv.close``), the flow records the stage as ``Interrupted``
(:class:`RunInterrupted`) and the draft folders are removed on the way out. After ``kill -9``
of the CLI the kernel signals each worker and the server (``PR_SET_PDEATHSIG``), so nothing it
started keeps running; the next run removes the dead run's stale cache lock
(:mod:`tasks.locking`) and resumes from the last stored stage.

Run as ``python -m flows.lifetime serve FD OWNER_PID``, this module is the server process.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

#: monotonic times of the SIGINTs this process received inside :func:`run_lifetime`
_SIGINTS: list[float] = []


def _record_sigint(signum, frame) -> None:
    """Python's own SIGINT handler (it raises KeyboardInterrupt), noting the time first: a library
    can swallow the KeyboardInterrupt (pydantic-core turns one raised inside a serializer into a
    PydanticSerializationError, with no ``__cause__``), and the run must still end as interrupted."""
    _SIGINTS.append(time.monotonic())
    signal.default_int_handler(signum, frame)


def sigint_since(t0: float) -> bool:
    """Whether this process received a SIGINT at or after ``t0`` (``time.monotonic()``)."""
    return bool(_SIGINTS) and _SIGINTS[-1] >= t0


@contextlib.contextmanager
def recording_sigint() -> Iterator[None]:
    """Install :func:`_record_sigint` for the block, where SIGINT has Python's default handler
    and this is the main thread (elsewhere: nothing changes)."""
    if threading.current_thread() is not threading.main_thread() or (
        signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    ):
        yield
        return
    signal.signal(signal.SIGINT, _record_sigint)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)


#: seconds a stopped server gets to shut down before it is killed
STOP_GRACE_S = 5.0
#: the least time the server gets to start: a first start creates its database, which took
#: 60 s on this project's 2-core machine while other runs shared it (Prefect's default is 20 s)
MIN_STARTUP_S = 120.0


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) ended the run during a stage.

    Attributes:
        summary: the run summary (see ``flows.per_object.object_flow``): its last row is the
            interrupted stage, state ``Interrupted``; the rows before it are stored stages.
        stage: the interrupted stage's name.
    """

    def __init__(self, summary: dict[str, Any], stage: str):
        seconds = summary["stages"][-1].get("seconds") if summary.get("stages") else None
        super().__init__(
            f"stage {stage} was interrupted after {seconds:.1f} s and stored nothing; the stages before it "
            "are stored: run the same command again to resume from there"
        )
        self.summary = summary
        self.stage = stage

    @classmethod
    def during(cls, stage: str, started: float, summary: dict[str, Any], run_started: float) -> RunInterrupted:
        """The interruption of ``stage``: appends its ``Interrupted`` row to ``summary["stages"]``.

        Args:
            stage: the stage's name.
            started: ``time.perf_counter()`` when the stage began.
            summary: the run summary, its ``stages`` the rows of the stages that ran before.
            run_started: ``time.perf_counter()`` when the run began.
        """
        now = time.perf_counter()
        summary["stages"].append(
            {"name": stage, "state": "Interrupted", "artifact_id": None, "seconds": round(now - started, 3)}
        )
        summary["seconds"] = round(now - run_started, 3)
        return cls(summary, stage)


class ServerStartError(RuntimeError):
    """The run's Prefect server did not start."""


class PrefectServer:
    """A Prefect API server for one run, in a process group of its own.

    Args:
        log_path: where the server's output goes.
        startup_timeout_s: seconds to wait for its health check.
    """

    def __init__(self, log_path: Path, startup_timeout_s: float):
        self.log_path = Path(log_path)
        self.startup_timeout_s = float(startup_timeout_s)
        self.process: subprocess.Popen | None = None
        self.port: int | None = None

    @property
    def api_url(self) -> str:
        return f"http://127.0.0.1:{self.port}/api"

    def start(self) -> PrefectServer:
        """Start the server and wait until it answers; raises :class:`ServerStartError` if it does not."""
        from prefect.settings import get_current_settings

        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.bind(("127.0.0.1", 0))  # the kernel's free port, held from here on: no race for it
        sock.listen(128)
        self.port = sock.getsockname()[1]
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, **get_current_settings().to_environment_variables(exclude_unset=True)}
        try:
            with open(self.log_path, "ab") as log:
                self.process = subprocess.Popen(
                    [sys.executable, "-m", "flows.lifetime", "serve", str(sock.fileno()), str(os.getpid())],
                    pass_fds=(sock.fileno(),),
                    process_group=0,  # out of the terminal's foreground group: Ctrl-C is not for it
                    stdin=subprocess.DEVNULL,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    env=env,
                )
        finally:
            sock.close()  # the server holds its own copy
        self._wait_healthy()
        return self

    def _wait_healthy(self) -> None:
        deadline = time.monotonic() + self.startup_timeout_s
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                self.stop()
                raise ServerStartError(
                    f"the run's Prefect server exited with code {self.process.returncode} while starting; "
                    f"its log: {self.log_path}"
                )
            try:
                with urllib.request.urlopen(f"{self.api_url}/health", timeout=2.0) as reply:
                    if reply.status == 200:
                        return
            except (urllib.error.URLError, OSError):
                pass
            time.sleep(0.1)
        self.stop()
        raise ServerStartError(
            f"the run's Prefect server did not answer within {self.startup_timeout_s:.0f} s (its log: "
            f"{self.log_path}); raise PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS, or start one with "
            "`prefect server start` and set PREFECT_API_URL"
        )

    def stop(self) -> None:
        """Stop the server (SIGTERM, then SIGKILL after :data:`STOP_GRACE_S`) and wait for it."""
        if self.process is None or self.process.poll() is not None:
            return
        self.process.terminate()
        try:
            self.process.wait(STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


def _drain_prefect_workers() -> None:
    """Send the logs and events Prefect still queues (task states among them) to the server
    before it stops, as ``prefect_test_harness`` does."""
    from prefect.events.worker import EventsWorker
    from prefect.logging.handlers import APILogHandler

    with contextlib.suppress(Exception):  # a worker that never started has nothing to send
        APILogHandler.flush()
    with contextlib.suppress(Exception):
        EventsWorker.drain_all(timeout=STOP_GRACE_S)


@contextlib.contextmanager
def run_lifetime(log_path: Path | None = None) -> Iterator[PrefectServer | None]:
    """The scope of one run in the CLI's process (see the module docstring); its SIGINTs are
    recorded (:func:`recording_sigint`).

    Args:
        log_path: the run's server log; default ``$GEN2REAL_HOME/logs/prefect-server.log``.

    Yields:
        The run's own server, or None when ``PREFECT_API_URL`` names one already.
    """
    from prefect.settings import (
        PREFECT_API_URL,
        PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS,
        temporary_settings,
    )

    from gen2real.home import Home

    with contextlib.ExitStack() as stack:
        stack.enter_context(recording_sigint())
        if PREFECT_API_URL.value():
            yield None
            return
        path = log_path or Home.from_env().root / "logs" / "prefect-server.log"
        server = PrefectServer(path, max(PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS.value(), MIN_STARTUP_S))
        stack.callback(server.stop)
        server.start()
        stack.enter_context(temporary_settings(updates={PREFECT_API_URL: server.api_url}))
        stack.callback(_drain_prefect_workers)  # runs first: while the server still answers
        yield server


def _serve(fd: int, owner: int) -> None:
    """The server process: Prefect's API as its embedded server runs it, on socket ``fd``,
    ended by SIGTERM from its owner or by its owner's death."""
    from gen2real.procs import die_with, process_alive

    die_with(owner, signal.SIGTERM)  # uvicorn shuts down cleanly on SIGTERM

    def last_resort() -> None:  # the owner is gone and a clean shutdown hangs: end anyway
        while process_alive(owner):
            time.sleep(0.5)
        time.sleep(STOP_GRACE_S)
        os._exit(1)

    threading.Thread(target=last_resort, name="owner-watchdog", daemon=True).start()
    import uvicorn
    from prefect.server.api.server import create_app

    sock = socket.socket(fileno=fd)
    config = uvicorn.Config(create_app(ephemeral=True, final=True), log_level="error", lifespan="on")
    uvicorn.Server(config).run(sockets=[sock])


if __name__ == "__main__":
    if len(sys.argv) != 4 or sys.argv[1] != "serve":
        sys.exit("usage: python -m flows.lifetime serve FD OWNER_PID")
    _serve(int(sys.argv[2]), int(sys.argv[3]))
