"""``gen2real bench --only server``: the cached rerun of the quick flow through a persistent
server (``gen2real server start``) against the embedded per-run server, side by side.

Each rerun is a ``gen2real run OBJECT --profile quick --json`` subprocess (what a user types) in
this process's ``GEN2REAL_HOME``, whose store must already hold the run (the first call computes
it). The persistent server is the home's own when one is up, else one started for the benchmark
and stopped after it; the embedded runs are told to ignore it (``GEN2REAL_SERVER=embedded``). The
two ways alternate run by run, so a drift of the machine's load hits both alike.
"""

from __future__ import annotations

import json
import os
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _run(object_id: str, env: dict[str, str]) -> tuple[float, set[str]]:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "flows.cli", "run", object_id, "--profile", "quick", "--json"],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=1800)  # fmt: skip
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"gen2real run failed ({proc.returncode}): {proc.stderr[-2000:]}")
    doc = json.loads(proc.stdout.strip().splitlines()[-1])
    return wall, {s["state"] for s in doc["stages"]}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bench_server(object_id: str = "025_mug", repeats: int = 5) -> dict:
    from flows import server
    from gen2real.home import Home

    home = Home.from_env().ensure()
    base = {k: v for k, v in os.environ.items() if k != "PREFECT_API_URL"}
    embedded = {**base, "GEN2REAL_SERVER": "embedded"}
    _run(object_id, embedded)  # computes what is missing, so that every timed run is a cached rerun
    started_here = server.running_url(home) is None
    info = server.start(home, port=_free_port()) if started_here else server.read_info(home)
    try:
        persistent = {**base, "PREFECT_API_URL": info.url}
        times: dict[str, list[float]] = {"embedded": [], "persistent": []}
        for _ in range(repeats):
            for label, env in (("embedded", embedded), ("persistent", persistent)):
                wall, states = _run(object_id, env)
                if states != {"Cached"}:
                    raise RuntimeError(f"a timed rerun was not fully cached: {states}")
                times[label].append(wall)
    finally:
        if started_here:
            server.stop(home)
    med = {k: statistics.median(v) for k, v in times.items()}
    return {"object": object_id, "repeats": repeats, "runs_s": times, "embedded_s": med["embedded"],
            "persistent_s": med["persistent"], "ratio": med["embedded"] / med["persistent"],
            "server_started_for_bench": started_here}  # fmt: skip
