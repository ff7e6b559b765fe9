"""Store upkeep: gc on a store with two versions of a stage keeps what today's code makes, what
kept artifacts descend from and what a later cache record points to; its records go first."""

from __future__ import annotations

import json
from datetime import UTC, datetime, timedelta

import pytest

from gen2real.ops import gc
from gen2real.store import ArtifactDraft, ArtifactStore


def _put(store, stage, version, code, payload, parents=None, key=None, obj="025_mug"):
    d = ArtifactDraft(type="Scene", schema_version=1, stage=stage, stage_version=version, backend="mujoco",
                      parents=parents or {}, cache_key=key, provenance={"code": code, "object_id": obj})  # fmt: skip
    d.path("x.bin").write_bytes(payload)
    return store.put(d).id


def _record(results, key, artifact_id):
    results.mkdir(parents=True, exist_ok=True)
    ref = {"__class__": "artifacts_schema.manifest.ArtifactRef", "data": {"id": artifact_id, "type": "Scene"}}
    (results / key).write_text(json.dumps({"metadata": {}, "result": json.dumps({"id": artifact_id, "type": "Scene",
                                                                                  "wrapped": ref})}))  # fmt: skip


@pytest.fixture()
def world(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    results = tmp_path / "results"
    ids = {
        "root_v1": _put(store, "collision", "1", "c1", b"root", key="k-root"),
        "scene_v1": _put(store, "scene", "1", "s-old", b"scene one", key="k-s1"),
        "scene_v1_older": _put(store, "scene", "1", "s-old", b"scene zero", key="k-s0"),
    }
    ids["scene_v2"] = _put(store, "scene", "2", "s-new", b"scene two", parents={"collision": ids["root_v1"]},
                           key="k-s2")  # fmt: skip
    ids["cutoff"] = _put(store, "scene", "1", "s-old", b"same content", key="k-first")
    for name, key in [("root_v1", "k-root"), ("scene_v1", "k-s1"), ("scene_v1_older", "k-s0"), ("scene_v2", "k-s2"),
                      ("cutoff", "k-later")]:  # fmt: skip
        _record(results, key, ids[name])
    _record(results, "k-gone", "f" * 64)
    current = {"scene": ("2", "s-new"), "collision": ("2", "c2")}
    return store, results, ids, current


def test_gc_plan_on_two_versions_of_a_stage(world):
    store, results, ids, current = world
    items, damaged = gc.scan(store, current)
    assert not damaged
    plan = gc.plan(items, gc.cache_records(results))
    gone = {i.id for i in plan.delete}
    assert gone == {ids["scene_v1"], ids["scene_v1_older"]}
    assert plan.why_kept[ids["scene_v2"]] == "current"
    assert plan.why_kept[ids["root_v1"]] == "a kept artifact descends from it"  # superseded, but a parent
    assert plan.why_kept[ids["cutoff"]] == "a cache record of a later run points to it"
    assert [p.name for p in plan.dangling] == ["k-gone"]
    assert [p.name for p in plan.records[ids["scene_v1"]]] == ["k-s1"]
    newest = gc.plan(items, gc.cache_records(results), keep_last=2)  # the cut-off scene and one v1 scene
    assert len(newest.delete) == 1 and {i.id for i in newest.delete} < gone
    young = gc.plan(items, gc.cache_records(results), older_than_days=1.0)
    assert young.delete == []  # everything here is seconds old
    later = gc.plan(items, gc.cache_records(results), older_than_days=1.0, now=datetime.now(UTC) + timedelta(days=2))
    assert {i.id for i in later.delete} == gone


def test_gc_apply_deletes_records_first_and_leaves_the_rest_readable(world):
    store, results, ids, current = world
    items, _ = gc.scan(store, current)
    plan = gc.plan(items, gc.cache_records(results))
    assert gc.apply(store, plan) == 2
    assert not store.exists(ids["scene_v1"]) and not (results / "k-s1").exists() and not (results / "k-gone").exists()
    for name in ("root_v1", "scene_v2", "cutoff"):
        assert store.is_intact(ids[name])
    assert (results / "k-s2").exists() and (results / "k-later").exists()
    again, _ = gc.scan(store, current)
    assert gc.plan(again, gc.cache_records(results)).delete == []  # nothing more to do


def test_usage_per_type_and_object(world):
    store, _, ids, current = world
    items, _ = gc.scan(store, current)
    use = gc.usage(items)
    assert use["type"][0]["name"] == "Scene" and use["type"][0]["artifacts"] == len(ids)
    assert use["object"][0] == {"name": "025_mug", "artifacts": len(ids), "bytes": sum(i.bytes for i in items)}


def test_stage_codes_name_every_stage_of_the_graph():
    from flows.stages import STAGES
    from tasks.registry import stage_codes

    codes = stage_codes()
    for stage in STAGES:
        policy = stage.load().cache_policy
        assert codes[policy.stage][0] == str(policy.version) and len(codes[policy.stage][1]) == 64
