"""The Prefect server on PostgreSQL (slow tier): scripts/postgres.sh starts a cluster in a
temporary home, `gen2real server start --database-url` runs on it, a quick flow goes through it,
and its runs are read back from the API and from the database itself."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from tests.ops import free_port

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow


@pytest.fixture()
def cluster(tmp_path):
    if not list(Path("/usr/lib/postgresql").glob("*/bin/initdb")):
        pytest.skip("needs Debian's postgresql package (apt-get install postgresql)")
    home = tmp_path / "home"
    home.mkdir()
    # the cluster's folder: under /tmp itself, which the postgres user (the owner when tests run
    # as root) can reach; pytest's own temporary folders are private to their user
    data = Path(tempfile.mkdtemp(prefix="gen2real-pg-"))
    if os.geteuid() == 0:
        shutil.chown(data, "postgres")
    env = {**os.environ, "GEN2REAL_HOME": str(home), "GEN2REAL_PG_PORT": str(free_port()), "GEN2REAL_PG_DIR": str(data)}
    env.pop("PREFECT_API_URL", None)
    t0 = time.perf_counter()
    url = subprocess.run(["bash", "scripts/postgres.sh", "start"], cwd=REPO, env=env, capture_output=True, text=True,
                         timeout=120, check=True).stdout.strip()  # fmt: skip
    print(f"postgres started in {time.perf_counter() - t0:.1f} s: {url}")
    yield env, url
    subprocess.run(["bash", "scripts/postgres.sh", "stop"], cwd=REPO, env=env, timeout=60)
    shutil.rmtree(data, ignore_errors=True)


def test_a_quick_flow_through_a_server_on_postgres(cluster):
    import httpx

    env, url = cluster
    cli = [sys.executable, "-m", "flows.cli"]
    port = str(free_port())
    started = subprocess.run([*cli, "server", "start", "--database-url", url, "--port", port, "--json"], cwd=REPO,
                             env=env, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert started.returncode == 0, started.stderr[-3000:]
    doc = json.loads(started.stdout)
    assert doc["database"] == url and doc["healthy"]
    try:
        t0 = time.perf_counter()
        run = subprocess.run([*cli, "run", "025_mug", "--profile", "quick", "--until", "scene", "--json"], cwd=REPO,
                             env=env, capture_output=True, text=True, timeout=900)  # fmt: skip
        assert run.returncode == 0, run.stderr[-3000:]
        print(f"quick flow through scene on the postgres-backed server: {time.perf_counter() - t0:.1f} s")
        run_id = json.loads(run.stdout.strip().splitlines()[-1])["flow_run_id"]
        api = httpx.get(f"{doc['url']}/flow_runs/{run_id}", timeout=10).json()
        assert api["state"]["type"] == "COMPLETED"
        psql = sorted(Path("/usr/lib/postgresql").glob("*/bin/psql"))[-1]
        pg_port = env["GEN2REAL_PG_PORT"]
        cmd = [str(psql), "-h", "127.0.0.1", "-p", pg_port, "-U", "gen2real", "-d", "prefect", "-tAc",
               f"SELECT state_type FROM flow_run WHERE id = '{run_id}'"]  # fmt: skip
        rows = subprocess.run(cmd, capture_output=True, text=True, timeout=30, check=True).stdout.split()
        assert rows == ["COMPLETED"]
        tasks = subprocess.run([*cmd[:-1], f"SELECT count(*) FROM task_run WHERE flow_run_id = '{run_id}'"],
                               capture_output=True, text=True, timeout=30, check=True).stdout.strip()  # fmt: skip
        assert int(tasks) >= 2  # collision and scene
    finally:
        subprocess.run([*cli, "server", "stop"], cwd=REPO, env=env, timeout=120)
