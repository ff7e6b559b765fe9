"""Cache keys are content keys: config, backend, parents, seed, and the stage's own code."""

from pathlib import Path

import pytest

from artifacts_schema import ArtifactRef
from gen2real.config import load_config
from tasks import caching
from tasks.caching import code_closure, code_digest, stage_cache_key
from tasks.runtime import Runtime

pytestmark = pytest.mark.smoke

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


def test_a_stage_code_is_its_import_closure_inside_the_project():
    scene = dict(code_closure("tasks.scene"))
    retarget = dict(code_closure("tasks.retarget"))
    assert "gen2real.scene.stage" in scene and "tasks.stage" in scene and "gen2real.store.store" in scene
    assert "gen2real.retarget.optimizer" in retarget and "gen2real.robot.kinematics" in retarget
    assert not any(m.startswith("gen2real.retarget") for m in scene)  # the scene does not run retargeting
    assert not any(m.startswith(("torch", "prefect", "numpy")) for m in retarget)  # only the project's own source
    # lazy imports inside function bodies count: the policy task imports the trainer in its body
    assert "gen2real.control.train" in dict(code_closure("tasks.policy"))


@pytest.mark.parametrize("task", ["tasks.video", "tasks.parse", "tasks.align", "tasks.piom_clean"])
def test_the_piom_model_is_in_no_key_but_its_own(task):
    # the cache machinery reads piom.weights through a torch-free module: a change to PIOM's network,
    # losses or training re-keys its training and its stage, not the stored videos, parses and the
    # clean pretraining sequences (it once re-keyed all 128 of them)
    names = {n for n, _ in code_closure(task)}
    assert not names & {"gen2real.piom.modeling", "gen2real.piom.train", "gen2real.piom.losses", "gen2real.piom.data"}
    assert "gen2real.piom.modeling" in {n for n, _ in code_closure("tasks.piom")}


def test_the_tables_code_is_not_in_the_training_key():
    # Table III / II live in tasks/piom_report.py: a change to a table (its metrics, its markdown)
    # re-keys the report, not the 13-minute training of each weights it reads
    train = {n for n, _ in code_closure("tasks.piom_data")}
    assert not train & {"tasks.piom_report", "gen2real.piom.metrics"}
    assert {"tasks.piom_report", "gen2real.piom.metrics"} <= {n for n, _ in code_closure("tasks.piom_report")}
    # the error decomposition is the report's alone: not even stage 5 (whose metrics it is not) keys on it
    stage = {n for n, _ in code_closure("tasks.piom")}
    assert "gen2real.piom.error_parts" not in train | stage
    assert "gen2real.piom.error_parts" in {n for n, _ in code_closure("tasks.piom_report")}


def test_editing_a_retarget_module_changes_the_retarget_key_and_not_the_scene_key(monkeypatch):
    from tasks.retarget import retarget_task
    from tasks.scene import scene_task

    before = retarget_task.cache_policy.key(_inputs()), scene_task.cache_policy.key(_inputs())
    target = caching.PROJECT_ROOT / "gen2real" / "retarget" / "optimizer.py"
    original = caching.read_source

    def edited(path: Path) -> bytes:
        data = original(path)
        return data + b"\n# an edit\n" if path == target else data

    monkeypatch.setattr(caching, "read_source", edited)
    code_closure.cache_clear()
    try:
        after = retarget_task.cache_policy.key(_inputs()), scene_task.cache_policy.key(_inputs())
        assert code_digest("tasks.retarget") != code_digest("tasks.scene")
    finally:
        code_closure.cache_clear()
    assert after[0] != before[0] and after[1] == before[1]


def test_the_draft_of_a_task_carries_the_key_prefect_caches_under(home, quick_config):
    from tasks.collision import collision_task

    runtime = Runtime.create(home)
    cfg = quick_config.collision.model_copy(update={"method": "convex_hull"})
    ref = collision_task.fn(object_id="011_banana", config=cfg, runtime=runtime)
    m = runtime.store().get(ref.id).manifest
    inputs = {"object_id": "011_banana", "config": cfg, "runtime": runtime}
    assert m.cache_key == collision_task.cache_policy.key(inputs)
    assert m.stage == "collision" and m.config == cfg.model_dump(mode="json")
    assert m.provenance["code"] == code_digest("tasks.collision") and m.provenance["object_id"] == "011_banana"


def test_a_new_setting_re_keys_no_stage_code(monkeypatch):
    """The configuration's declarations are not stage code: a stage keys on its config *values*
    (above), so adding a field to the schema (or to PIOM's configuration) keeps every stage's code
    digest, while an edit to a stage's own algorithm still changes it."""
    stages = ("tasks.scene", "tasks.video", "tasks.parse", "tasks.piom", "tasks.piom_data", "tasks.evaluate")
    before = {t: code_digest(t) for t in stages}
    edits = {
        caching.PROJECT_ROOT / "gen2real" / "config" / "schema.py",
        caching.PROJECT_ROOT / "gen2real" / "piom" / "configuration.py",
        caching.PROJECT_ROOT / "gen2real" / "piom" / "data.py",
    }
    original = caching.read_source

    def edited(path: Path) -> bytes:
        data = original(path)
        return data + b"\n# a new field\n" if path in edits else data

    monkeypatch.setattr(caching, "read_source", edited)
    code_closure.cache_clear()
    try:
        after = {t: code_digest(t) for t in stages}
    finally:
        code_closure.cache_clear()
    changed = {t for t in stages if after[t] != before[t]}
    assert changed == {"tasks.piom", "tasks.piom_data"}  # only the stages that run gen2real/piom/data.py
    for t in stages:
        assert not {n for n, _ in code_closure(t)} & caching.KEY_EXEMPT_MODULES
