"""``gen2real bench --only parallel``: two quick-profile flows at once against one alone.

Each run is a ``gen2real run OBJECT --profile quick --until STAGE --json`` subprocess (the CLI's
own code path: ``python -m flows.cli``) with a fresh ``GEN2REAL_HOME`` of its own, so nothing is
cached and each has its own store and embedded Prefect server. First one alone, then two started
together; the figure is the slower of the two against the one alone. Two runs sharing the
machine's cores perfectly would take 2x; the target is 2.3x (before the thread setting, libgomp's
spinning threads made the parse stage ~10x slower beside another run, see
:mod:`gen2real.threads`).

The runs inherit this process's thread setting (``gen2real bench --threads N`` or
``GEN2REAL_THREADS``; by default each takes the cores it may use, as a user's two runs would).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

REPO = Path(__file__).resolve().parents[1]
#: where the timed runs stop: through ``parse`` (the stage the slowdown was seen in) one quick
#: run of the mug takes about 1-3 min alone on a 2-core machine
UNTIL = "parse"
TARGET_RATIO = 2.3
TIMEOUT_S = 1800.0


@dataclass
class FlowRun:
    """One timed ``gen2real run`` subprocess.

    Args:
        wall_s: s, from start to exit, as the caller saw it.
        stages: per stage, its seconds (as the run's summary reports them).
        home: the run's GEN2REAL_HOME (removed after the benchmark).
    """

    wall_s: float
    stages: dict[str, float]
    home: str


@dataclass
class _Running:
    proc: subprocess.Popen
    log: TextIO
    started: float
    home: Path


def _start(home: Path, object_id: str, until: str | None) -> _Running:
    cmd = [sys.executable, "-m", "flows.cli", "run", object_id, "--profile", "quick", "--json"]
    cmd += ["--until", until] if until else []
    env = {**os.environ, "GEN2REAL_HOME": str(home)}
    env.pop("PREFECT_HOME", None)  # the run's Prefect home goes under its own GEN2REAL_HOME
    log = (home / "bench-run.log").open("w")
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=log, text=True,
                            start_new_session=True)  # fmt: skip
    return _Running(proc, log, time.perf_counter(), home)


def _finish(run: _Running, timeout_s: float) -> FlowRun:
    proc, log_path = run.proc, run.home / "bench-run.log"
    try:
        stdout, _ = proc.communicate(timeout=max(1.0, run.started + timeout_s - time.perf_counter()))
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise RuntimeError(f"a benchmark run took over {timeout_s:.0f} s; its log: {log_path}") from None
    finally:
        run.log.close()
    wall = time.perf_counter() - run.started
    if proc.returncode != 0:
        raise RuntimeError(f"a benchmark run failed (exit {proc.returncode}): {stdout.strip()[-1000:]}\n"
                           f"{log_path.read_text()[-2000:]}")  # fmt: skip
    doc = json.loads(stdout.strip().splitlines()[-1])
    return FlowRun(wall, {s["name"]: s["seconds"] for s in doc["stages"]}, str(run.home))


def _run_together(n: int, object_id: str, until: str | None, root: Path, timeout_s: float) -> list[FlowRun]:
    running: list[_Running] = []
    try:
        for i in range(n):
            home = root / f"run-{i}"
            home.mkdir(parents=True)
            running.append(_start(home, object_id, until))
        with ThreadPoolExecutor(len(running)) as pool:  # each run's exit timed as it happens
            return list(pool.map(lambda r: _finish(r, timeout_s), running))
    finally:  # an error or Ctrl-C here: no run goes on alone
        for r in running:
            if r.proc.poll() is None:
                os.killpg(r.proc.pid, signal.SIGKILL)
                r.proc.wait()


def bench_parallel(object_id: str = "025_mug", until: str | None = UNTIL, timeout_s: float = TIMEOUT_S) -> dict:
    """One quick flow of ``object_id`` through ``until`` (None: the whole flow) alone, then two
    together, each from an empty home.

    Returns:
        ``alone_s`` (s), ``together_s`` (s, each run), ``ratio`` (slower of the two / alone),
        ``stages`` (the alone run's and each paired run's stage seconds), ``threads`` (the
        runs' ``GEN2REAL_THREADS``), ``cores``, ``load_before`` / ``load_after`` (1-minute load
        average: what else the machine was running).
    """
    from gen2real.threads import available_cores, thread_budget

    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="gen2real-bench-parallel-") as tmp:
        (alone,) = _run_together(1, object_id, until, Path(tmp) / "alone", timeout_s)
        pair = _run_together(2, object_id, until, Path(tmp) / "pair", timeout_s)
    slower = max(r.wall_s for r in pair)
    return {"object": object_id, "until": until or "the whole flow", "alone_s": alone.wall_s,
            "together_s": [r.wall_s for r in pair], "ratio": slower / alone.wall_s, "target": TARGET_RATIO,
            "stages": {"alone": alone.stages, **{f"together {i + 1}": r.stages for i, r in enumerate(pair)}},
            "threads": thread_budget(), "cores": available_cores(), "load_before": load_before,
            "load_after": os.getloadavg()[0]}  # fmt: skip
