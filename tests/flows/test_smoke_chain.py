"""The smoke tier's one flow: a cached chain of quick stages, no PPO (seconds to a minute)."""

import pytest

from flows.stages import planned, stage_names
from gen2real.config import load_config
from gen2real.store import ArtifactStore

pytestmark = pytest.mark.smoke

CHAIN = ["collision.method=convex_hull", "demo_source=ground_truth"]


def test_a_quick_chain_completes_then_is_cached(prefect_harness, home):
    from flows.per_object import object_flow

    names = stage_names(planned(load_config("quick", CHAIN), until="retarget"))
    assert names == ("collision", "scene", "video", "depth", "retarget")
    first = object_flow(object_id="025_mug", profile="quick", overrides=CHAIN, until="retarget")
    second = object_flow(object_id="025_mug", profile="quick", overrides=CHAIN, until="retarget")
    assert [(r["name"], r["state"]) for r in first["stages"]] == [(n, "Completed") for n in names]
    assert [(r["name"], r["state"]) for r in second["stages"]] == [(n, "Cached") for n in names]
    assert [r["artifact_id"] for r in first["stages"]] == [r["artifact_id"] for r in second["stages"]]
    store = ArtifactStore(home.store)
    for row in first["stages"]:
        m = store.get(row["artifact_id"]).manifest
        assert m.stage == row["name"] and m.cache_key and m.provenance["code"]
