"""The per-object flow under one Prefect test server: Completed → Cached, reruns, repairs."""

import shutil
import threading
from pathlib import Path

import pytest

from artifacts_schema import CollisionAssetRecord, RobotTrajectoryRecord, SceneRecord
from gen2real.errors import UnknownObjectError
from gen2real.store import ArtifactStore

# real, fast settings; these tests are about the flow's wiring, caching and control stages, so
# they read the GroundTruth hand (the parsed path has its own test below)
FAST = ["collision.method=convex_hull", "policy.total_timesteps=1024", "demo_source=ground_truth"]


def _run(**kw):
    from flows.per_object import object_flow

    kw.setdefault("object_id", "025_mug")
    kw.setdefault("profile", "quick")
    kw.setdefault("overrides", FAST)
    return object_flow(**kw)


STAGES = ("collision", "scene", "video", "depth", "retarget", "policy", "policy_absolute", "evaluate")


def _all(state):
    return dict.fromkeys(STAGES, state)


def _states(summary):
    return {s["name"]: s["state"] for s in summary["stages"]}


def _ids(summary):
    return {s["name"]: s["artifact_id"] for s in summary["stages"]}


def test_completed_then_cached(prefect_harness, home):
    first = _run()
    assert _states(first) == _all("Completed")
    second = _run()
    assert _states(second) == _all("Cached")
    assert _ids(first) == _ids(second)
    assert first["flow_run_id"] != second["flow_run_id"]
    store = ArtifactStore(home.store)
    scene = store.get(_ids(first)["scene"])
    assert scene.manifest.parents == {"collision": _ids(first)["collision"]}
    assert (home.results / scene.manifest.cache_key).exists()  # the key Prefect cached under
    depth = store.get(_ids(first)["depth"]).manifest
    assert depth.metrics["abs_rel"] < 0.05 and depth.metrics["delta_1_25"] > 0.9  # the default depth settings
    video = first["stages"][2]["artifacts"]
    gt = store.get(video["ground_truth"]).manifest
    assert gt.type == "GroundTruth" and gt.parents["video"] == video["video"]
    rec = SceneRecord.read_mcap(scene.path("scene.mcap"))
    assert rec.object_id == "025_mug" and rec.collision_asset_id == _ids(first)["collision"]


def test_changed_scene_setting_reruns_only_the_scene(prefect_harness, home):
    base = _run()
    changed = _run(overrides=[*FAST, "scene.camera.elevation_deg=30"])
    assert _states(changed) == {**_all("Completed"), "collision": "Cached"}
    assert _ids(changed)["scene"] != _ids(base)["scene"]
    seeded = _run(seed=5)
    assert _states(seeded) == {**_all("Completed"), "collision": "Cached"}


def test_changed_depth_setting_reruns_only_depth(prefect_harness, home):
    base = _run()
    changed = _run(overrides=[*FAST, "depth.mono_sim.noise=0.02"])
    assert _states(changed) == {**_all("Cached"), "depth": "Completed"}  # nothing downstream reads depth yet
    assert _ids(changed)["video"] == _ids(base)["video"] and _ids(changed)["depth"] != _ids(base)["depth"]


def test_changed_collision_setting_reruns_both(prefect_harness, home):
    base = _run()
    changed = _run(overrides=["collision.method=coacd", "collision.max_convex_hull=4", *FAST[1:]])
    assert _states(changed) == _all("Completed")
    assert _ids(changed)["collision"] != _ids(base)["collision"]


@pytest.mark.parametrize("damage", ["delete", "tamper", "cache_record"])
def test_damaged_artifact_or_record_is_recomputed(prefect_harness, home, damage):
    first = _run()
    store = ArtifactStore(home.store)
    scene_id = _ids(first)["scene"]
    folder = Path(store.get(scene_id).path("scene.mcap")).parent
    if damage == "delete":
        shutil.rmtree(folder)
    elif damage == "tamper":
        data = bytearray((folder / "scene.mcap").read_bytes())
        data[len(data) // 2] ^= 0x01
        (folder / "scene.mcap").write_bytes(bytes(data))
    else:
        for record in home.results.iterdir():
            record.write_text("{garbage")
    again = _run()
    if damage == "cache_record":
        assert _states(again) == _all("Completed")
    else:  # the same scene content comes back with the same id, so what follows stays cached
        assert _states(again) == {**_all("Cached"), "scene": "Completed"}
    assert _ids(again)["scene"] == scene_id  # deterministic: the same content, the same id
    assert store.is_intact(scene_id)
    if damage == "tamper":  # the damaged copy is kept aside, not lost
        assert len(list((home.store / ".quarantine").iterdir())) == 1
    assert _states(_run()) == _all("Cached")


def test_unknown_object_fails_before_any_stage(prefect_harness, home):
    with pytest.raises(UnknownObjectError, match="closest: 025_mug"):
        _run(object_id="025_mugg")
    assert not any(home.store.glob("??/*"))


def test_a_failing_stage_ends_the_run_with_its_error_and_keeps_what_was_stored(prefect_harness, home):
    """The network depth backend without weights fails at the depth stage: the run stops there
    with the stage's own message, and the stages before it are stored (and cached next time)."""
    from flows.per_object import StageFailedError

    with pytest.raises(StageFailedError, match=r"stage depth failed.*weights") as err:
        _run(overrides=[*FAST, "depth.backend=network"])
    rows = err.value.summary["stages"]
    assert [r["name"] for r in rows] == ["collision", "scene", "video", "depth"]
    assert [r["state"] for r in rows][-1] == "Failed" and rows[-1]["artifact_id"] is None
    store = ArtifactStore(home.store)
    for row in rows[:-1]:
        assert store.get(row["artifact_id"]).manifest.stage == row["name"]
    again = _run(until="video")
    assert [r["state"] for r in again["stages"]] == ["Cached"] * 3


def test_two_runs_of_the_same_key_compute_once(prefect_harness, home):
    out: list = [None, None]

    def go(i):
        out[i] = _run(overrides=["collision.max_convex_hull=6", *FAST[1:]])

    threads = [threading.Thread(target=go, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=300)
    states = sorted(_states(o)["collision"] for o in out)
    assert states == ["Cached", "Completed"]
    assert _ids(out[0]) == _ids(out[1])


def test_task_logic_through_fn(prefect_harness, home, quick_config):
    from tasks.runtime import Runtime
    from tasks.scene import collision_task, scene_task

    runtime = Runtime.create(home)
    cfg = quick_config.model_copy(
        update={"collision": quick_config.collision.model_copy(update={"method": "convex_hull"})}
    )
    ref = collision_task.fn(object_id="011_banana", config=cfg.collision, runtime=runtime)
    store = runtime.store()
    asset = CollisionAssetRecord.read_mcap(store.get(ref.id).path("collision.mcap"))
    assert asset.object_id == "011_banana" and len(asset.parts) == 1 and asset.mass == 0.066
    scene_ref = scene_task.fn(object_id="011_banana", collision=ref, config=cfg.scene, seed=2, runtime=runtime)
    scene = store.get(scene_ref.id)
    assert set(scene.manifest.files) == {"scene.mcap", "preview.png"}
    assert scene.manifest.metrics["valid_depth_fraction"] > 0.5


def test_each_task_publishes_a_link_and_a_metrics_table(prefect_harness, home):
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import ArtifactFilter, ArtifactFilterKey

    summary = _run(object_id="005_tomato_soup_can")
    with get_client(sync_client=True) as client:
        for key, kind in [
            ("scene-005-tomato-soup-can", "markdown"),
            ("scene-005-tomato-soup-can-metrics", "table"),
            ("collision-005-tomato-soup-can-metrics", "table"),
            ("retarget-005-tomato-soup-can-metrics", "table"),
            ("retarget-005-tomato-soup-can-retarget", "markdown"),  # the figure's link
        ]:
            arts = client.read_artifacts(artifact_filter=ArtifactFilter(key=ArtifactFilterKey(any_=[key])))
            assert arts and arts[0].type == kind, key
        link = client.read_artifacts(
            artifact_filter=ArtifactFilter(key=ArtifactFilterKey(any_=["scene-005-tomato-soup-can"]))
        )
    assert any(a.type == "markdown" for a in link)
    assert _ids(summary)["scene"]


def test_retarget_stage_records_its_demo_source_and_reruns_alone(prefect_harness, home):
    base = _run()
    store = ArtifactStore(home.store)
    ids = _ids(base)
    rt = store.get(ids["retarget"])
    m = rt.manifest
    video = base["stages"][2]["artifacts"]
    assert m.type == "RobotTrajectory" and m.parents == {"source": video["ground_truth"], "scene": ids["scene"]}
    assert m.metrics["demo_source"] == "ground_truth" and m.provenance["demo_source"] == "ground_truth"
    assert base["demo_source"] == "ground_truth"
    rec = RobotTrajectoryRecord.read_mcap(rt.path("robot_trajectory.mcap"))
    assert rec.demo_source == "ground_truth" and rec.source_id == video["ground_truth"]
    assert len(m.metrics["tip_error_mm_per_frame"]) == len(rec.times) == m.metrics["frames"]
    assert m.metrics["joint_limit_violation_rad_max"] == 0.0 and m.metrics["coupling_violation_rad_max"] < 1e-12
    assert m.metrics["tip_error_mm_mean"] < 25.0
    assert "retarget.png" in m.files
    copy = _run(overrides=[*FAST, "retarget.method=copy"])  # the paper's "No Retargeting"
    downstream = {
        "retarget": "Completed",
        "policy": "Completed",
        "policy_absolute": "Completed",
        "evaluate": "Completed",
    }
    assert _states(copy) == {**_all("Cached"), **downstream}
    cm = store.get(_ids(copy)["retarget"]).manifest
    assert cm.backend == "copy" and cm.metrics["solver_iterations"] == 0
    assert cm.metrics["tip_error_mm_mean"] > m.metrics["tip_error_mm_mean"]
    clean = _run(overrides=[*FAST, "demo_source=ground_truth_clean"])
    assert _states(clean) == {**_all("Cached"), **downstream}
    assert store.get(_ids(clean)["retarget"]).manifest.metrics["demo_source"] == "ground_truth_clean"


def test_parsed_demo_source_runs_perception_and_feeds_retargeting(prefect_harness, home):
    from artifacts_schema import McapReader
    from artifacts_schema.perception import InteractionTrajectoryRecord

    overrides = ["collision.method=convex_hull"]  # demo_source defaults to parsed
    summary = _run(overrides=overrides, until="retarget")
    names = ["collision", "scene", "video", "depth", "parse", "align", "perception_quality", "retarget"]
    assert [s["name"] for s in summary["stages"]] == names and summary["demo_source"] == "parsed"
    assert set(_states(summary).values()) == {"Completed"}
    ids, store = _ids(summary), ArtifactStore(home.store)
    parse_row = next(s for s in summary["stages"] if s["name"] == "parse")
    hand, obj = (store.get(parse_row["artifacts"][k]).manifest for k in ("hand", "object"))
    assert hand.type == "HandTrajectory" and obj.type == "ObjectTrajectory" and "parse.png" in hand.files
    assert obj.metrics["valid_fraction"] > 0.8 and hand.metrics["valid_fraction"] > 0.8  # measured 0.875-1.0
    align = store.get(ids["align"])
    assert align.manifest.type == "InteractionTrajectory"
    assert align.manifest.parents["hand"] == hand.id and align.manifest.parents["object"] == obj.id
    it = InteractionTrajectoryRecord.read_mcap(align.path("interaction.mcap"))
    assert it.hand.frame == it.object.frame == "world" and len(it.object_points) == len(it.times)
    with McapReader(align.path("interaction.mcap")) as r:
        topics = r.topics()
    assert {"/tf", "/hand/state", "/hand/points", "/object/points", "/object/pose"} <= set(topics)
    quality = store.get(ids["perception_quality"]).manifest
    assert quality.type == "PerceptionReport" and quality.parents["interaction"] == ids["align"]
    # quick profile, convex-hull grasp: measured ADD-S 4.3 mm, MPJPE 106 mm (24 mm on the coacd video): the
    # bounds catch a lost object or hand, not the quality, which the perception tests and the note measure
    assert quality.metrics["add_s_mm"] < 15.0 and quality.metrics["mpjpe_world_mm"] < 150.0
    rt = store.get(ids["retarget"]).manifest
    assert rt.metrics["demo_source"] == "parsed" and rt.parents["source"] == ids["align"]
    again = _run(overrides=overrides, until="retarget")
    assert set(_states(again).values()) == {"Cached"}


def test_policy_and_evaluation_stages(prefect_harness, home):
    import pandas as pd

    from artifacts_schema import McapReader
    from artifacts_schema.evaluation import read_eval_info

    summary = _run()
    ids = _ids(summary)
    store = ArtifactStore(home.store)
    pol = store.get(ids["policy"]).manifest
    assert (
        pol.type == "Policy"
        and pol.backend == "sb3-ppo-residual"
        and pol.parents["robot_trajectory"] == ids["retarget"]
    )
    assert {"policy.zip", "vecnormalize.pkl", "learning_curve.png", "learning_curve.csv"} <= set(pol.files)
    assert pol.metrics["demo_source"] == "ground_truth" and pol.metrics["timesteps"] >= 1024
    assert pol.metrics["kept"] in {"best", "final"} and pol.metrics["kept_at_timesteps"] <= pol.metrics["timesteps"]
    assert store.get(ids["policy_absolute"]).manifest.backend == "sb3-ppo-absolute"
    ev = store.get(ids["evaluate"])
    m = ev.manifest
    assert m.type == "EvalReport" and m.parents["residual_policy"] == ids["policy"]
    assert m.metrics["demo_source"] == "ground_truth"
    closure = m.metrics["anchor_closure"]  # the demonstration lifts the mug: the anchor was closed on it
    assert closure["grasp_step"] > 0 and set(closure["contact"]) == {"thumb_pitch", "index", "middle", "ring", "pinky"}
    for v in ("residual", "replay", "absolute"):
        assert m.metrics[f"{v}.trials"] == 4 and 0.0 <= m.metrics[f"{v}.success_rate"] <= 1.0
    df = pd.read_parquet(ev.path("trials.parquet"))
    assert len(df) == 12 and set(df["variant"]) == {"residual", "replay", "absolute"}
    # the same randomized trials for every variant
    a = df[df.variant == "replay"][["dx", "dy", "yaw_deg"]].to_numpy()
    b = df[df.variant == "residual"][["dx", "dy", "yaw_deg"]].to_numpy()
    assert (a == b).all()
    info = read_eval_info(ev.path("rollouts.mcap"))
    assert set(info["summary"]) == {"residual", "replay", "absolute"} and len(info["rollouts"]) == 3
    assert info["criteria"]["translation_m"] == 0.03 and "every control step" in info["criteria"]["rule"]
    assert info["anchor_closure"] == closure
    with McapReader(ev.path("rollouts.mcap")) as r:
        assert r.topics()["/rollout/contact_forces"] == "gen2real.ContactForces"
        assert sum(1 for _ in r.messages(["/rollout/joint_states"])) == sum(x["steps"] for x in info["rollouts"])
    assert _states(_run())["evaluate"] == "Cached"
