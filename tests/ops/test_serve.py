"""`gen2real serve` (slow tier): it registers both deployments on the running server (the nightly
with its cron schedule), runs a flow run triggered from the API in this process, and ends on Ctrl-C."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.ops import free_port

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow


def test_serve_registers_both_deployments_and_runs_one(tmp_path):
    import httpx

    env = {**os.environ, "GEN2REAL_HOME": str(tmp_path / "home")}
    env.pop("PREFECT_API_URL", None)
    cli = [sys.executable, "-m", "flows.cli"]
    start = [*cli, "server", "start", "--port", str(free_port()), "--json"]
    doc = json.loads(subprocess.run(start, cwd=REPO, env=env, capture_output=True, text=True, timeout=300,
                                    check=True).stdout)  # fmt: skip
    api = doc["url"]
    log = open(tmp_path / "serve.log", "w")  # noqa: SIM115
    serve = subprocess.Popen([*cli, "serve", "--profile", "quick"], cwd=REPO, env=env, stdout=log,
                             stderr=subprocess.STDOUT)  # fmt: skip
    try:
        deadline = time.monotonic() + 180
        names: dict = {}
        while time.monotonic() < deadline and len(names) < 2:
            rows = httpx.post(f"{api}/deployments/filter", json={}, timeout=10).json()
            names = {d["name"]: d for d in rows}
            time.sleep(1)
        assert set(names) == {"gen2real-object", "gen2real-nightly"}, names
        sched = names["gen2real-nightly"]["schedules"][0]["schedule"]
        assert sched["cron"] == "0 2 * * *" and sched["timezone"] == "UTC"
        assert "object_id" in names["gen2real-object"]["parameter_openapi_schema"]["required"]
        run = httpx.post(f"{api}/deployments/{names['gen2real-object']['id']}/create_flow_run",
                         json={"parameters": {"object_id": "025_mug", "profile": "quick", "until": "collision"}},
                         timeout=10).json()  # fmt: skip
        state = None
        while time.monotonic() < deadline + 300:
            state = httpx.get(f"{api}/flow_runs/{run['id']}", timeout=10).json()["state"]["type"]
            if state in ("COMPLETED", "FAILED", "CRASHED"):
                break
            time.sleep(2)
        assert state == "COMPLETED", (tmp_path / "serve.log").read_text()[-3000:]
    finally:
        serve.send_signal(signal.SIGINT)
        try:
            code = serve.wait(60)
        except subprocess.TimeoutExpired:
            serve.kill()
            code = None
        subprocess.run([*cli, "server", "stop"], cwd=REPO, env=env, timeout=120)
    assert code is not None, "gen2real serve did not end within 60 s of Ctrl-C"
