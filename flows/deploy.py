"""Deployments: the per-object flow and the nightly evaluation as Prefect deployments, triggered
from the UI (a run form with the flows' typed parameters) or by the nightly's cron schedule.

Two ways to run them, both against a started server (``gen2real server start``):

* ``gen2real serve``: this process registers both deployments and runs their flow runs itself
  (Prefect's ``serve``: each run a subprocess of it), until Ctrl-C;
* ``gen2real deploy --pool P`` registers them on a Prefect **process work pool** (created if
  missing) from this checkout's source; ``gen2real worker --pool P -n N`` starts N workers
  (``prefect worker start``) that pick the runs up, on this machine or on any that sees the same
  checkout path and store (``store.root``: a shared path or an fsspec URL). The nightly then fans
  its objects out over the pool (``nightly.work_pool``).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

from gen2real.errors import Gen2RealError

ROOT = Path(__file__).resolve().parents[1]
OBJECT = "gen2real-object"
NIGHTLY = "gen2real-nightly"
#: where each flow lives in the checkout (the process workers import it from there)
ENTRYPOINTS = {OBJECT: "flows/per_object.py:object_flow", NIGHTLY: "flows/nightly.py:nightly_flow"}


class DeployError(Gen2RealError):
    """A deployment could not be registered or served."""


def need_server() -> str:
    """The API URL runs and deployments go to; a clear error when there is none (an embedded,
    per-run server cannot hold deployments)."""
    from prefect.settings import PREFECT_API_URL

    url = PREFECT_API_URL.value()
    if not url:
        raise DeployError("deployments need a running Prefect server: start one with `gen2real server start` "
                          "(or point PREFECT_API_URL at yours)")  # fmt: skip
    from flows.server import healthy

    if not healthy(url):
        raise DeployError(f"no Prefect server answers at {url}: `gen2real server status` says more")
    return url


def _schedule(cfg):
    from prefect.schedules import Cron

    return Cron(cfg.nightly.cron, timezone=cfg.nightly.timezone)


def _nightly_parameters(cfg, profile: str | None) -> dict[str, Any]:
    return {"profile": profile} if profile else {}


def runner_deployments(cfg, profile: str | None = None) -> list:
    """Both deployments, for :func:`prefect.serve` (runs in this process's subprocesses)."""
    from flows.nightly import nightly_flow
    from flows.per_object import object_flow

    obj = object_flow.to_deployment(name=OBJECT, description="One object: image + instruction → … → evaluation.",
                                    tags=["gen2real"], parameters={"profile": profile or "default"})  # fmt: skip
    night = nightly_flow.to_deployment(name=NIGHTLY, schedules=[_schedule(cfg)], tags=["gen2real"],
                                       description="Every configured object; the trend table and its regressions.",
                                       parameters=_nightly_parameters(cfg, profile))  # fmt: skip
    return [obj, night]


def serve(cfg, profile: str | None = None) -> None:
    """Register both deployments and run their flow runs here until interrupted."""
    from prefect import serve as prefect_serve

    need_server()
    prefect_serve(*runner_deployments(cfg, profile), print_starting_message=True)


def ensure_pool(name: str) -> None:
    """Create the process work pool ``name`` unless it exists."""
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.actions import WorkPoolCreate
    from prefect.exceptions import ObjectAlreadyExists

    with get_client(sync_client=True) as client, contextlib.suppress(ObjectAlreadyExists):
        client.create_work_pool(WorkPoolCreate(name=name, type="process"))


def deploy(cfg, pool: str, profile: str | None = None) -> list[str]:
    """Register both deployments on the process work pool ``pool`` from this checkout's source;
    their ids."""
    from prefect import Flow

    need_server()
    ensure_pool(pool)
    env = {k: v for k, v in os.environ.items() if k.startswith("GEN2REAL_")}
    ids = []
    for name, entry in ENTRYPOINTS.items():
        flow = Flow.from_source(source=str(ROOT), entrypoint=entry)
        kwargs: dict[str, Any] = {"parameters": {"profile": profile or "default"} if name == OBJECT
                                  else _nightly_parameters(cfg, profile)}  # fmt: skip
        if name == NIGHTLY:
            kwargs["schedules"] = [_schedule(cfg)]
        kwargs.update(build=False, push=False, print_next_steps=False, ignore_warnings=True, tags=["gen2real"],
                      job_variables={"env": env, "working_dir": str(ROOT)})  # fmt: skip
        ids.append(str(flow.deploy(name=name, work_pool_name=pool, **kwargs)))
    return ids


def start_workers(pool: str, n: int, log_dir: Path) -> list[subprocess.Popen]:
    """``n`` ``prefect worker start`` processes on ``pool``, each in the caller's process group
    (Ctrl-C reaches them) and killed by the kernel if the caller dies (``kill -9``), their output
    in ``log_dir``."""
    from gen2real.procs import set_parent_death_signal

    need_server()
    log_dir.mkdir(parents=True, exist_ok=True)
    procs = []
    for i in range(n):
        log = open(log_dir / f"worker-{pool}-{i}.log", "ab")  # noqa: SIM115 (the worker holds it open)
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "prefect", "worker", "start", "--pool", pool, "--type", "process",
             "--name", f"gen2real-{os.uname().nodename}-{os.getpid()}-{i}"],
            stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, cwd=str(ROOT),
            preexec_fn=set_parent_death_signal))  # fmt: skip
    return procs


def stop_workers(procs: list[subprocess.Popen], grace_s: float = 20.0) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        try:
            p.wait(grace_s)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
