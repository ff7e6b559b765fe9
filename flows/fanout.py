"""Jobs fanned out over worker processes, each a flow run of its own on the owner's Prefect server.

``fanout.runner = dask`` (the default): each job is a Prefect task run on a Dask cluster
(tasks/fanout.py: a local one, or the scheduler at ``fanout.address``), its flow run nested in
it. ``pool``: a multiprocessing pool of this process. Either way the local workers are spawned,
die with the owner (:func:`gen2real.procs.worker_start`), ignore Ctrl-C (the owner ends them),
take their share of the owner's threads (:func:`gen2real.threads.start_worker`) and get the
owner's Prefect API URL and Gen2Real settings. A job that fails in the domain is reported
with its error and the others go on; a busy Prefect server (5xx, no connection) is retried; any
other error ends the run. Stored artifacts stay either way (every task is cached).
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable
from typing import Any

from prefect import task
from prefect.cache_policies import NO_CACHE

from gen2real.config.schema import FanoutConfig


def _start_worker(owner: int, workers: int, environ: dict[str, str]) -> None:
    from gen2real import threads
    from gen2real.procs import worker_start

    worker_start(owner)
    os.environ.update(environ)
    threads.start_worker(workers)


#: tries of a job whose Prefect server answered 5xx or could not be reached (it was busy, not the job wrong)
TRIES = 4


def _transient(exc: BaseException) -> bool:
    import httpx

    if isinstance(exc, httpx.HTTPStatusError):
        return exc.response.status_code >= 500
    return isinstance(exc, httpx.TransportError)


def _call(args: tuple[Callable[[dict], Any], dict]) -> tuple[dict, Any, str | None]:
    """``(job, result, None)``, or ``(job, None, error)`` for a job that failed in the domain (a
    :class:`~gen2real.errors.Gen2RealError`, or a stage that failed: a grasp the demonstrator cannot
    find). A busy server is retried; any other error is raised: a dataset must not quietly lose a
    sequence to it."""
    import time

    from flows.per_object import StageFailedError
    from gen2real.errors import Gen2RealError

    fn, job = args
    for attempt in range(TRIES):
        try:
            return job, fn(job), None
        except (Gen2RealError, StageFailedError) as exc:  # a stage of the job failed: its error says why
            return job, None, f"{type(exc).__name__}: {exc}"
        except Exception as exc:
            if not _transient(exc) or attempt == TRIES - 1:
                raise
            time.sleep(2.0 * (attempt + 1))
    raise AssertionError("unreachable")


@task(name="fanout-job", task_run_name="{name}", cache_policy=NO_CACHE, persist_result=False)
def job_task(fn: Callable[[dict], Any], job: dict, name: str) -> tuple[dict, Any, str | None]:
    """One job on a Dask worker: ``(job, result, error)`` as :func:`_call` gives it."""
    return _call((fn, job))


def run_jobs(fn: Callable[[dict], Any], jobs: list[dict], workers: int,
             on_done: Callable[[int, int, dict, str | None], None] | None = None,
             fanout: FanoutConfig | None = None) -> list[tuple[dict, Any, str | None]]:  # fmt: skip
    """``fn(job)`` for every job (``fn`` a module-level function), in ``workers`` processes (1: here)
    of ``fanout``'s runner (default Dask); ``(job, result, error)`` per job, in the order of ``jobs``;
    ``on_done(done, total, job, error)``."""
    from tasks.fanout import forwarded_environ, map_task

    fanout = fanout or FanoutConfig()
    results: list[tuple[dict, Any, str | None]] = []

    def collect(out):
        results.append(out)
        if on_done is not None:
            on_done(len(results), len(jobs), out[0], out[2])

    if workers <= 1 or len(jobs) <= 1:
        for j in jobs:
            collect(_call((fn, j)))
    elif fanout.runner == "dask":
        calls = [{"fn": fn, "job": j, "name": _name(j)} for j in jobs]
        map_task(job_task, calls, fanout, workers, lambda done, total, i, out: collect(out))
    else:
        environ = forwarded_environ()
        ctx = mp.get_context("spawn")
        with ctx.Pool(workers, initializer=_start_worker, initargs=(os.getpid(), workers, environ)) as pool:
            try:
                for out in pool.imap_unordered(_call, [(fn, j) for j in jobs]):
                    collect(out)
            except KeyboardInterrupt:
                pool.terminate()
                raise
    order = {_key(j): i for i, j in enumerate(jobs)}
    results.sort(key=lambda r: order[_key(r[0])])
    return results


def _name(job: dict) -> str:
    """A job's task run name: its short values (object, strategy, seed, setting...)."""
    flat = {**job, **(job.get("job") or {})} if isinstance(job.get("job"), dict) else job
    skip = ("job", "overrides", "profile", "instruction")
    parts = [str(v) for k, v in flat.items() if k not in skip and isinstance(v, str | int)]
    return " ".join(parts)[:120] or "job"


def _key(job: dict) -> str:
    import json

    return json.dumps(job, sort_keys=True, default=str)
