"""The fan-out through prefect-dask's DaskTaskRunner (tasks/fanout.py): the evaluation's trial
chunks give the rows the process pool gives, each piece is a task run, a local cluster's workers
are set up as the pool's are and end with the fan-out, a scheduler address from config is used,
and flow jobs keep their failure semantics on Dask."""

from __future__ import annotations

import os
import signal

import pytest
from prefect import task
from prefect.cache_policies import NO_CACHE

from gen2real.config.schema import FanoutConfig

pytestmark = pytest.mark.usefixtures("prefect_harness")


@task(name="worker-facts", cache_policy=NO_CACHE, persist_result=False)
def worker_facts(i: int) -> dict:
    from distributed import get_worker

    return {"i": i, "pid": os.getpid(), "ppid": os.getppid(), "scheduler": get_worker().scheduler.address,
            "sigint_ignored": signal.getsignal(signal.SIGINT) == signal.SIG_IGN,
            "threads": os.environ.get("GEN2REAL_THREADS")}  # fmt: skip


def _alive(pid: int) -> bool:
    from gen2real.procs import process_alive

    return process_alive(pid)


def test_a_local_cluster_runs_each_piece_in_a_worker_set_up_like_the_pools_and_ends_with_it(monkeypatch):
    from tasks.fanout import map_task

    monkeypatch.setenv("GEN2REAL_THREADS", "2")
    seen = []
    out = map_task(worker_facts, [{"i": i} for i in range(4)], FanoutConfig(), workers=2,
                   on_done=lambda done, total, i, r: seen.append((done, total, i)))  # fmt: skip
    assert [o["i"] for o in out] == [0, 1, 2, 3]  # the order of the calls, whatever finished first
    assert sorted(d for d, _, _ in seen) == [1, 2, 3, 4] and {t for _, t, _ in seen} == {4}
    pids = {o["pid"] for o in out}
    assert os.getpid() not in pids and 1 <= len(pids) <= 2  # worker processes, at most the two asked for
    assert all(o["ppid"] == os.getpid() for o in out)  # children of this process (PR_SET_PDEATHSIG reaches them)
    assert all(o["sigint_ignored"] for o in out)  # Ctrl-C is the owner's to handle
    assert {o["threads"] for o in out} == {"1"}  # each worker its share of the owner's 2 threads
    assert not any(_alive(p) for p in pids)  # the cluster ended with the fan-out


def test_a_scheduler_address_from_config_is_used():
    from distributed import LocalCluster

    from tasks.fanout import map_task

    with LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
        out = map_task(worker_facts, [{"i": 7}], FanoutConfig(address=cluster.scheduler_address), workers=4)
    assert out[0]["i"] == 7 and out[0]["scheduler"] == cluster.scheduler_address


def test_a_failed_piece_raises_its_error():
    from tasks.fanout import map_task

    @task(name="fails", cache_policy=NO_CACHE, persist_result=False)
    def fails(i: int) -> int:
        if i == 1:
            raise KeyError(f"piece {i}")
        return i

    with pytest.raises(KeyError, match="piece 1"):
        map_task(fails, [{"i": 0}, {"i": 1}], FanoutConfig(), workers=2)


def test_the_evaluation_gives_the_same_rows_on_dask_as_in_the_pool(quick_config, tmp_path):
    from gen2real.control.evaluate import evaluate_variants
    from gen2real.control.synthetic import box_task
    from tasks.evaluate import _chunk_mapper
    from tasks.runtime import Runtime

    class Progress:
        def __init__(self):
            self.seen: list[float] = []

        def update(self, percent: float) -> None:
            self.seen.append(percent)

    control_cfg = quick_config.control
    gtask = box_task(control_cfg, seconds=0.5)
    cfg = quick_config.evaluate.model_copy(update={"trials": 3, "n_envs": 2, "strengths": ("default",)})
    runtime = Runtime(home=str(tmp_path), store_url=str(tmp_path / "store"))
    progress = Progress()
    mapper = _chunk_mapper(runtime, cfg.n_envs, progress)
    assert mapper is not None  # dask is the default runner
    dask_df, dask_summary = evaluate_variants(gtask, control_cfg, cfg, {"replay": None}, seed=3, map_chunks=mapper)
    pool_df, pool_summary = evaluate_variants(gtask, control_cfg, cfg, {"replay": None}, seed=3)
    assert dask_df.equals(pool_df) and dask_summary == pool_summary
    assert len(dask_df) == 3 and sorted(progress.seen) == [40.0, 80.0]  # two chunks, each reported
    # the pool runner, or a single worker, runs no cluster
    pool_runtime = runtime.model_copy(update={"fanout": FanoutConfig(runner="pool")})
    assert _chunk_mapper(pool_runtime, 2, progress) is None and _chunk_mapper(runtime, 1, progress) is None


def _job(job: dict) -> int:
    from gen2real.errors import Gen2RealError

    if job["name"] == "no-grasp":
        raise Gen2RealError("no grasp of the part")
    if job["name"] == "bug":
        raise KeyError("x")
    return job["value"] * 2


def test_flow_jobs_on_dask_keep_their_failure_semantics():
    from flows import fanout

    jobs = [{"name": "ok", "value": 1}, {"name": "no-grasp", "value": 2}, {"name": "two", "value": 3}]
    done = fanout.run_jobs(_job, jobs, workers=2, fanout=FanoutConfig())
    assert [(j["name"], r, e) for j, r, e in done] == [
        ("ok", 2, None), ("no-grasp", None, "Gen2RealError: no grasp of the part"), ("two", 6, None)]  # fmt: skip
    with pytest.raises(KeyError):
        fanout.run_jobs(_job, [{"name": "bug", "value": 0}, {"name": "ok", "value": 1}], workers=2)


def test_without_a_prefect_server_the_fanout_refuses_to_start():
    from prefect.settings import PREFECT_API_URL, temporary_settings

    from tasks.fanout import FanoutError, map_task

    refused = pytest.raises(FanoutError, match=r"fanout\.runner=pool")
    with temporary_settings(restore_defaults={PREFECT_API_URL}), refused:
        map_task(worker_facts, [{"i": 0}, {"i": 1}], FanoutConfig(), workers=2)


def test_every_stage_task_pickles_by_reference():
    """A stage's task run context (its task included) goes to the Dask workers of a fan-out inside
    it; by value, a stage task would drag its module's globals along (a ContextVar among them)."""
    import pickle

    import cloudpickle

    from flows.stages import STAGES

    for stage in STAGES:
        task_obj = stage.load()
        again = pickle.loads(cloudpickle.dumps(task_obj))
        assert again.fn is task_obj.fn, stage.name
