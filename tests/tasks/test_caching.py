"""Cache keys are content keys; stale locks of killed runs do not block."""

import json
import os
import socket
import subprocess
import sys

from artifacts_schema import ArtifactRef
from gen2real.config import load_config
from tasks.caching import StaleAwareLockManager, stage_cache_key
from tasks.runtime import Runtime

REF = ArtifactRef(id="a" * 64, type="CollisionAsset", schema_version=1)


def _inputs(**kw):
    base = {
        "object_id": "025_mug",
        "collision": REF,
        "config": load_config("quick").scene,
        "seed": 0,
        "runtime": Runtime(home="/h1", store_url="/h1/store"),
    }
    base.update(kw)
    return base


def test_key_depends_on_content_only():
    k = stage_cache_key("scene", "1", _inputs())
    assert k == stage_cache_key("scene", "1", _inputs())
    # where things live is not what they are
    assert k == stage_cache_key("scene", "1", _inputs(runtime=Runtime(home="/h2", store_url="memory://x")))
    changed = [
        stage_cache_key("scene", "2", _inputs()),
        stage_cache_key("video", "1", _inputs()),
        stage_cache_key("scene", "1", _inputs(seed=1)),
        stage_cache_key("scene", "1", _inputs(object_id="011_banana")),
        stage_cache_key("scene", "1", _inputs(config=load_config("quick", ["scene.camera.width=100"]).scene)),
        stage_cache_key("scene", "1", _inputs(collision=REF.model_copy(update={"id": "b" * 64}))),
    ]
    assert len({k, *changed}) == 1 + len(changed)


def test_backend_weights_enter_the_key(tmp_path):
    from pydantic import BaseModel

    class NetCfg(BaseModel):
        backend: str
        weights_path: str

    w = tmp_path / "w.pt"
    w.write_bytes(b"weights v1")
    k1 = stage_cache_key("depth", "1", {"config": NetCfg(backend="network", weights_path=str(w))})
    w.write_bytes(b"weights v2")
    assert stage_cache_key("depth", "1", {"config": NetCfg(backend="network", weights_path=str(w))}) != k1


def test_lock_of_a_dead_process_is_stale(tmp_path):
    mgr = StaleAwareLockManager(tmp_path)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    host = socket.gethostname()
    (tmp_path / "k1.lock").write_text(
        json.dumps({"holder": "run-1", "expiration": None, "host": host, "pid": dead.pid})
    )
    assert not mgr.is_locked("k1")
    assert not (tmp_path / "k1.lock").exists()
    # a live holder keeps its lock
    (tmp_path / "k2.lock").write_text(
        json.dumps({"holder": "run-2", "expiration": None, "host": host, "pid": os.getpid()})
    )
    assert mgr.is_locked("k2")
    # another host's lock is never judged from here
    (tmp_path / "k4.lock").write_text(
        json.dumps({"holder": "run-4", "expiration": None, "host": "elsewhere", "pid": dead.pid})
    )
    assert mgr.is_locked("k4")
    # locks this manager takes record their holder's pid
    assert mgr.acquire_lock("k3", holder="run-3")
    assert json.loads((tmp_path / "k3.lock").read_text())["pid"] == os.getpid()
    assert mgr.is_locked("k3") and mgr.is_lock_holder("k3", "run-3")
    mgr.release_lock("k3", "run-3")
    assert not (tmp_path / "k3.lock").exists()
