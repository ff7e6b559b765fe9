"""A stage's independent pieces fanned out through a Prefect task runner: prefect-dask's
``DaskTaskRunner`` on a local cluster of this machine, or on a running Dask scheduler
(``fanout.address``) whose workers share the store.

Each piece is a Prefect task run of its own (the UI lists them under the run that fanned them
out). A local cluster's worker processes hold one thread each (one piece at a time), ignore
Ctrl-C, die with the process that started them and take their share of its threads: what
:mod:`gen2real.procs` and :mod:`gen2real.threads` give the multiprocessing pool (``fanout.runner
= pool``), the peer this path is benchmarked against (``gen2real bench --only fanout``). The
cluster is closed when the fan-out ends, whether it finished, failed or was interrupted.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Callable, Iterator
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin
from prefect import Task

from gen2real.config.schema import FanoutConfig

#: environment a worker gets from its owner: the project's settings and the Prefect server to report to
FORWARDED = ("PREFECT_", "GEN2REAL_", "OMP_", "MKL_", "OPENBLAS_")


def forwarded_environ() -> dict[str, str]:
    """The owner's ``PREFECT_*`` / ``GEN2REAL_*`` / thread variables, and the Prefect API URL it
    uses (which a test harness may have set in a settings context rather than the environment)."""
    from prefect.settings import PREFECT_API_URL

    environ = {k: v for k, v in os.environ.items() if k.startswith(FORWARDED)}
    if PREFECT_API_URL.value():
        environ["PREFECT_API_URL"] = PREFECT_API_URL.value()
    return environ


class WorkerStart(WorkerPlugin):
    """A Dask worker plugin that makes each worker of a local cluster one of
    ``workers`` processes of ``owner_pid``: it ignores SIGINT, dies with its owner and applies its
    share of the owner's thread budget before any piece runs."""

    name = "gen2real-worker-start"

    def __init__(self, owner_pid: int, workers: int):
        self.owner_pid = owner_pid
        self.workers = workers

    def setup(self, worker: Any = None) -> None:
        from gen2real import threads
        from gen2real.procs import worker_start

        if os.getpid() != self.owner_pid:  # a worker thread of the owner itself (processes=False) has none to set
            worker_start(self.owner_pid)
            threads.start_worker(self.workers)


class FanoutError(RuntimeError):
    """A fan-out that cannot start: its workers would have no Prefect server to report to."""


@contextlib.contextmanager
def _quiet(name: str = "distributed", level: int = logging.WARNING) -> Iterator[None]:
    """Dask's scheduler and nannies log every worker's start and end at INFO: keep to warnings."""
    logger = logging.getLogger(name)
    before = logger.level
    logger.setLevel(max(level, before))
    try:
        yield
    finally:
        logger.setLevel(before)


@contextlib.contextmanager
def dask_runner(cfg: FanoutConfig, workers: int) -> Iterator[Any]:
    """A started ``DaskTaskRunner``: connected to ``cfg.address``, or on a new local cluster of
    ``workers`` processes (closed on exit).

    Raises:
        FanoutError: no Prefect server is set (``PREFECT_API_URL``): in Prefect's ephemeral mode
            each worker would start a temporary server of its own and report its task runs there,
            where no one sees them (``gen2real`` commands run inside a server of their own).
    """
    from prefect.settings import PREFECT_API_URL
    from prefect_dask import DaskTaskRunner

    if not PREFECT_API_URL.value():
        raise FanoutError(
            "fanout.runner=dask needs a Prefect server its workers can report to, and none is set: run inside a "
            "gen2real command (each runs a server), set PREFECT_API_URL, or use --set fanout.runner=pool"
        )
    if cfg.address:
        with _quiet(), DaskTaskRunner(address=cfg.address) as runner:
            yield runner
        return
    from distributed import LocalCluster

    with _quiet():
        cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1, processes=True,
                               dashboard_address=None, env=forwarded_environ())  # fmt: skip
        with cluster:
            try:
                with DaskTaskRunner(cluster=cluster) as runner:
                    runner.client.register_plugin(WorkerStart(os.getpid(), max(1, workers)))
                    yield runner
            except BaseException:  # interrupted or failed: no piece is worth waiting for
                _kill_workers(cluster)
                raise


def _kill_workers(cluster: Any) -> None:
    """End a local cluster's worker processes now (SIGKILL): a graceful close lets each finish
    its piece first, seconds that a Ctrl-C should not wait for. The cluster then closes at once."""
    import signal

    for nanny in list(getattr(cluster, "workers", {}).values()):
        pid = getattr(nanny, "pid", None)
        if pid:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)


def map_task(
    task: Task,
    calls: list[dict[str, Any]],
    cfg: FanoutConfig,
    workers: int,
    on_done: Callable[[int, int, int, Any], None] | None = None,
) -> list[Any]:
    """``task(**call)`` for every call, each a task run on the Dask cluster of ``cfg`` (``workers``
    local processes); the results in the order of ``calls``; ``on_done(done, total, index, result)`` as each
    finishes. A failed piece raises its error; the cluster is closed either way.
    """
    from prefect.futures import as_completed

    if not calls:
        return []
    with dask_runner(cfg, min(workers, len(calls))) as runner:
        futures = [runner.submit(task, parameters=call) for call in calls]
        index = {f.task_run_id: i for i, f in enumerate(futures)}
        results: list[Any] = [None] * len(calls)
        for n, future in enumerate(as_completed(futures), start=1):
            i = index[future.task_run_id]
            results[i] = future.result()
            if on_done is not None:
                on_done(n, len(calls), i, results[i])
    return results
