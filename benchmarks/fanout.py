"""``gen2real bench --only fanout``: the evaluation's trial chunks run three ways, side by side.

The same chunks of anchor-replay trials on the synthetic can task (``gen2real.control.synthetic``:
a closed anchor lifting a can, contact-rich as a real evaluation is) run one after another in
this process, in the multiprocessing pool (``fanout.runner=pool``) and as Prefect task runs on a
local Dask cluster through prefect-dask's ``DaskTaskRunner`` (the default, ``fanout.runner=dask``).
Each fan-out pays its start (worker processes that import the simulator, a cluster's scheduler)
inside its time, as a stage does. The rows of all three are checked equal: the runner changes
where trials run, never what they give.
"""

from __future__ import annotations

import time
from pathlib import Path


class _Quiet:
    def update(self, percent: float) -> None:
        return None


def bench_fanout(trials: int = 400, chunks: int = 2, repeats: int = 1) -> dict:
    """Seconds per way for ``trials`` replay trials of the can lift in ``chunks`` chunks (the best
    of ``repeats``); ``speedup_*`` against the serial run, ``dask_vs_pool``."""
    import tempfile

    from flows.lifetime import run_lifetime
    from gen2real.config import load_config
    from gen2real.control import with_closure
    from gen2real.control.evaluate import evaluate_variants, run_chunk
    from gen2real.control.synthetic import can_task
    from tasks.evaluate import _chunk_mapper
    from tasks.runtime import Runtime

    cfg = load_config("default")
    task = with_closure(can_task(cfg.control), cfg.control)
    ecfg = cfg.evaluate.model_copy(update={"trials": trials, "n_envs": chunks, "variants": ("replay",)})
    # a server of its own unless one is set: the Dask workers report their task runs to it
    with tempfile.TemporaryDirectory(prefix="gen2real-bench-fanout-") as tmp, run_lifetime(Path(tmp) / "server.log"):
        runtime = Runtime(home=tmp, store_url=tmp + "/store")
        ways = {
            "serial": lambda jobs: [run_chunk(j) for j in jobs],
            "pool": None,
            "dask": _chunk_mapper(runtime, chunks, _Quiet()),
        }
        seconds_by, frames = {}, {}
        for name, mapper in ways.items():
            best = float("inf")
            for _ in range(repeats):
                t0 = time.perf_counter()
                df, _ = evaluate_variants(task, cfg.control, ecfg, {"replay": None}, seed=0, map_chunks=mapper)
                best = min(best, time.perf_counter() - t0)
            seconds_by[name], frames[name] = best, df
    if not (frames["serial"].equals(frames["pool"]) and frames["serial"].equals(frames["dask"])):
        raise RuntimeError("bench fanout: the three ways gave different trial rows")
    return {
        "trials": trials,
        "chunks": chunks,
        "control_steps": task.reference.steps,
        **{f"{k}_s": round(v, 2) for k, v in seconds_by.items()},
        "speedup_pool": round(seconds_by["serial"] / seconds_by["pool"], 2),
        "speedup_dask": round(seconds_by["serial"] / seconds_by["dask"], 2),
        "dask_vs_pool": round(seconds_by["dask"] / seconds_by["pool"], 2),
    }
