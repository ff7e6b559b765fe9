"""A persistent local Prefect server: ``gen2real server start | stop | status``.

``gen2real run`` (and every other flow command) starts an embedded server for each run, 5-10 s
before the first stage, and the run's history is in the UI only while that server lives. A
persistent server keeps one API (and UI) up between runs: ``gen2real server start`` launches
``prefect server start`` in a session of its own (it outlives the command, Ctrl-C in the
terminal does not reach it) with its Prefect home and database under ``GEN2REAL_HOME``::

    server/server.json   who runs it: pid, process group, URL, database, log, start time
    prefect/prefect.db   its SQLite database (the embedded servers' too: one history)
    logs/server.log      its output

and ``gen2real run`` uses it whenever it answers (``PREFECT_API_URL`` set by hand wins). A
team's server keeps its history in PostgreSQL instead: ``server.database_url`` (or
``--database-url``), e.g. what ``scripts/postgres.sh start`` prints.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from dataclasses import asdict, dataclass
from pathlib import Path

from gen2real.errors import Gen2RealError
from gen2real.home import Home
from gen2real.procs import process_alive

#: seconds a stopped server gets before it is killed
STOP_GRACE_S = 15.0


class ServerError(Gen2RealError):
    """The persistent server could not be started, reached or stopped."""


@dataclass(frozen=True)
class ServerInfo:
    """What ``server.json`` records about a started server."""

    pid: int
    pgid: int
    url: str  # the API URL (``.../api``)
    database: str  # "sqlite:<path>" or the PostgreSQL URL without its password
    log: str
    started: float

    @property
    def ui_url(self) -> str:
        return self.url.removesuffix("/api")


def state_file(home: Home) -> Path:
    return home.root / "server" / "server.json"


def healthy(api_url: str, timeout: float = 2.0) -> bool:
    """Whether a Prefect API answers its health check at ``api_url``."""
    try:
        with urllib.request.urlopen(f"{api_url.rstrip('/')}/health", timeout=timeout) as reply:
            return reply.status == 200
    except (urllib.error.URLError, OSError, ValueError):
        return False


def read_info(home: Home) -> ServerInfo | None:
    """The recorded server, or None (no record, an unreadable one, or its process is gone: the
    record is removed then)."""
    path = state_file(home)
    try:
        info = ServerInfo(**json.loads(path.read_text()))
    except FileNotFoundError:
        return None
    except (ValueError, TypeError):
        path.unlink(missing_ok=True)
        return None
    if not process_alive(info.pid):
        path.unlink(missing_ok=True)
        return None
    return info


def running_url(home: Home | None = None) -> str | None:
    """The persistent server's API URL if one is recorded and answers, else None."""
    info = read_info(home or Home.from_env())
    return info.url if info is not None and healthy(info.url) else None


def _redact(url: str) -> str:
    """A database URL without its password."""
    from urllib.parse import urlsplit, urlunsplit

    parts = urlsplit(url)
    if parts.password:
        netloc = parts.netloc.replace(f":{parts.password}@", ":***@")
        return urlunsplit(parts._replace(netloc=netloc))
    return url


def start(home: Home, host: str = "127.0.0.1", port: int = 4200, database_url: str | None = None,
          ui: bool = True, timeout_s: float = 180.0) -> ServerInfo:  # fmt: skip
    """Start the persistent server (or return the one already up) and wait for its health check.

    Raises:
        ServerError: the port is taken by something else, or the server exited or did not answer
            within ``timeout_s`` (its log is named).
    """
    home.ensure()
    current = read_info(home)
    if current is not None:
        if healthy(current.url):
            return current
        raise ServerError(f"a server (pid {current.pid}) is recorded but does not answer at {current.url}; "
                          "run `gen2real server stop` first")  # fmt: skip
    url = f"http://{host}:{port}/api"
    if healthy(url):
        raise ServerError(f"another Prefect server already answers at {url}: stop it or pick --port")
    log = home.root / "logs" / "server.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "PREFECT_HOME": str(home.prefect), "PREFECT_SERVER_ANALYTICS_ENABLED": "false",
           "PREFECT_UI_ENABLED": "true" if ui else "false", "PREFECT_SERVER_UI_ENABLED": "true" if ui else "false",
           "PREFECT_UI_API_URL": url}  # fmt: skip
    env.pop("PREFECT_API_URL", None)
    if database_url:
        env["PREFECT_API_DATABASE_CONNECTION_URL"] = database_url
        database = _redact(database_url)
    else:
        env.pop("PREFECT_API_DATABASE_CONNECTION_URL", None)
        database = f"sqlite:{home.prefect / 'prefect.db'}"
    cmd = [sys.executable, "-m", "prefect", "server", "start", "--host", host, "--port", str(port),
           "--analytics-off", "--ui" if ui else "--no-ui"]  # fmt: skip
    with open(log, "ab") as out:
        out.write(f"\n--- gen2real server start {time.strftime('%Y-%m-%d %H:%M:%S')}: {' '.join(cmd)}\n".encode())
        out.flush()
        proc = subprocess.Popen(cmd, start_new_session=True, stdin=subprocess.DEVNULL, stdout=out,
                                stderr=subprocess.STDOUT, env=env)  # fmt: skip
    info = ServerInfo(proc.pid, proc.pid, url, database, str(log), time.time())
    path = state_file(home)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(asdict(info)))
    os.replace(tmp, path)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            path.unlink(missing_ok=True)
            raise ServerError(f"the server exited with code {proc.returncode} while starting; its log: {log}")
        if healthy(url):
            return info
        time.sleep(0.2)
    _stop_group(info)
    path.unlink(missing_ok=True)
    raise ServerError(f"the server did not answer at {url} within {timeout_s:.0f} s; its log: {log}")


def _stop_group(info: ServerInfo) -> None:
    try:
        os.killpg(info.pgid, signal.SIGTERM)
    except ProcessLookupError:
        return
    deadline = time.monotonic() + STOP_GRACE_S
    while time.monotonic() < deadline:
        if not process_alive(info.pid):
            break
        time.sleep(0.1)
    with contextlib.suppress(ProcessLookupError):  # the rest of the group too, whatever the leader did
        os.killpg(info.pgid, signal.SIGKILL)


def stop(home: Home) -> ServerInfo | None:
    """Stop the recorded server and everything in its process group; the one stopped, or None."""
    info = read_info(home)
    if info is None:
        return None
    _stop_group(info)
    state_file(home).unlink(missing_ok=True)
    return info


def status(home: Home) -> dict:
    """The recorded server's state for ``gen2real server status``."""
    info = read_info(home)
    if info is None:
        return {"running": False}
    return {"running": True, "healthy": healthy(info.url), **asdict(info), "ui": info.ui_url,
            "uptime_s": round(time.time() - info.started, 1)}  # fmt: skip
