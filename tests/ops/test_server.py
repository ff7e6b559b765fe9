"""The persistent local server: start, status, stop (nothing left running), and `gen2real run`
going through it while it is up."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from flows import server
from gen2real.home import Home
from tests.ops import free_port

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.fixture()
def running(tmp_path):
    home = Home(tmp_path / "home").ensure()
    info = server.start(home, port=free_port(), ui=False)
    yield home, info
    server.stop(home)


def test_start_status_stop(running):
    home, info = running
    assert server.healthy(info.url) and server.running_url(home) == info.url
    assert server.start(home, port=1) == info  # already up: the same server, whatever the port
    doc = server.status(home)
    assert doc["running"] and doc["healthy"] and doc["database"] == f"sqlite:{home.prefect / 'prefect.db'}"
    stopped = server.stop(home)
    assert stopped is not None and stopped.pid == info.pid
    deadline = time.monotonic() + 10
    while server.process_alive(info.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not server.process_alive(info.pid) and not server.healthy(info.url)
    assert server.status(home) == {"running": False} and server.stop(home) is None
    assert not server.state_file(home).exists()


def test_a_dead_servers_record_is_dropped(tmp_path):
    home = Home(tmp_path / "home").ensure()
    path = server.state_file(home)
    path.parent.mkdir(parents=True)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    path.write_text(json.dumps({"pid": dead.pid, "pgid": dead.pid, "url": "http://127.0.0.1:9/api",
                                "database": "sqlite:x", "log": "x", "started": 0.0}))  # fmt: skip
    assert server.read_info(home) is None and not path.exists()
    path.write_text("{not json")
    assert server.read_info(home) is None and not path.exists()


def test_the_port_of_another_server_is_refused(running, tmp_path):
    _, info = running
    other = Home(tmp_path / "other").ensure()
    port = int(info.url.rsplit(":", 1)[1].split("/")[0])
    with pytest.raises(server.ServerError, match="already answers"):
        server.start(other, port=port)


def test_gen2real_run_uses_the_server_while_it_is_up(running):
    import httpx

    home, info = running
    env = {**os.environ, "GEN2REAL_HOME": str(home.root)}
    env.pop("PREFECT_API_URL", None)
    cmd = [sys.executable, "-m", "flows.cli", "run", "025_mug", "--profile", "quick", "--until", "collision", "--json"]
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    run_id = json.loads(proc.stdout.strip().splitlines()[-1])["flow_run_id"]
    reply = httpx.get(f"{info.url}/flow_runs/{run_id}", timeout=10)
    assert reply.status_code == 200 and reply.json()["state"]["type"] == "COMPLETED"
    assert not (home.root / "logs" / "prefect-server.log").exists()  # no embedded server was started
