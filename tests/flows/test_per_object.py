"""The per-object flow under one Prefect test server: Completed → Cached, reruns, repairs.

The quick chain of the mug is computed once per session in one shared home (``chain``); tests
that change a setting run beside it in that home (only what the change touches recomputes), and
tests that damage the store work on a copy of it.
"""

import shutil
import threading
from pathlib import Path

import pytest

from artifacts_schema import CollisionAssetRecord, RobotTrajectoryRecord, SceneRecord
from flows.stages import STAGES, Stage, planned, stage_names
from gen2real.config import load_config
from gen2real.errors import RunCheckError, UnknownObjectError
from gen2real.home import Home
from gen2real.store import ArtifactStore

# real, fast settings; these tests are about the flow's wiring, caching and control stages, so
# they read the GroundTruth hand (the parsed path has its own test below)
FAST = ["collision.method=convex_hull", "policy.total_timesteps=1024", "demo_source=ground_truth"]
#: the stages the FAST chain runs, read from the graph (not written out again here)
NAMES = stage_names(planned(load_config("quick", FAST)))


def _run(**kw):
    from flows.per_object import object_flow

    kw.setdefault("object_id", "025_mug")
    kw.setdefault("profile", "quick")
    kw.setdefault("overrides", FAST)
    return object_flow(**kw)


def _all(state, names=NAMES):
    return dict.fromkeys(names, state)


def _upto(stage: str) -> tuple[str, ...]:
    return NAMES[: NAMES.index(stage) + 1]


def _states(summary):
    return {s["name"]: s["state"] for s in summary["stages"]}


def _ids(summary):
    return {s["name"]: s["artifact_id"] for s in summary["stages"]}


@pytest.fixture(scope="session")
def chain(prefect_harness, session_dir):
    """The FAST chain of the mug in the session's shared home: (home, first summary, second summary)."""
    home = Home(session_dir / "chain-home").ensure()
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GEN2REAL_HOME", str(home.root))
        first = _run()
        second = _run()
    return home, first, second


@pytest.fixture()
def shared(chain, monkeypatch):
    """The shared home for one test (its runs reuse the chain's artifacts)."""
    monkeypatch.setenv("GEN2REAL_HOME", str(chain[0].root))
    return chain[0]


@pytest.fixture()
def copied(chain, tmp_path, monkeypatch):
    """A copy of the shared home, for a test that damages the store."""
    root = tmp_path / "home"
    shutil.copytree(chain[0].root, root, symlinks=True)
    monkeypatch.setenv("GEN2REAL_HOME", str(root))
    return Home(root)


def test_completed_then_cached(chain):
    home, first, second = chain
    assert _states(first) == _all("Completed")
    assert _states(second) == _all("Cached")
    assert _ids(first) == _ids(second)
    assert first["flow_run_id"] != second["flow_run_id"]
    assert first["strategy"] == {"name": "body_power", "part": "body", "grasp_type": "power"}
    store = ArtifactStore(home.store)
    scene = store.get(_ids(first)["scene"])
    assert scene.manifest.parents == {"collision": _ids(first)["collision"]}
    assert (home.results / scene.manifest.cache_key).exists()  # the key Prefect cached under
    depth = store.get(_ids(first)["depth"]).manifest
    assert depth.metrics["abs_rel"] < 0.05 and depth.metrics["delta_1_25"] > 0.9  # the default depth settings
    video_row = first["stages"][NAMES.index("video")]
    video = store.get(video_row["artifacts"]["video"]).manifest
    assert video.metrics["strategy"] == "body_power" and video.metrics["strategy_grasp_type"] == "power"
    gt = store.get(video_row["artifacts"]["ground_truth"]).manifest
    assert gt.type == "GroundTruth" and gt.parents["video"] == video.id
    rec = SceneRecord.read_mcap(scene.path("scene.mcap"))
    assert rec.object_id == "025_mug" and rec.collision_asset_id == _ids(first)["collision"]
    for row in first["stages"]:  # every manifest carries the key it was made under
        assert store.get(row["artifact_id"]).manifest.cache_key is not None, row["name"]


def test_changed_scene_setting_reruns_from_the_scene(shared):
    upto = _upto("retarget")
    base = _run(until="retarget")
    changed = _run(overrides=[*FAST, "scene.camera.elevation_deg=30"], until="retarget")
    assert _states(changed) == {**_all("Completed", upto), "collision": "Cached"}
    assert _ids(changed)["scene"] != _ids(base)["scene"]
    seeded = _run(seed=5, until="retarget")
    assert _states(seeded) == {**_all("Completed", upto), "collision": "Cached"}


def test_changed_depth_setting_reruns_only_depth(shared, chain):
    changed = _run(overrides=[*FAST, "depth.mono_sim.noise=0.02"])
    assert _states(changed) == {**_all("Cached"), "depth": "Completed"}  # with GroundTruth, nothing reads depth
    base = chain[1]
    assert _ids(changed)["video"] == _ids(base)["video"] and _ids(changed)["depth"] != _ids(base)["depth"]


def test_changed_collision_setting_reruns_both(shared, chain):
    changed = _run(overrides=["collision.method=coacd", "collision.max_convex_hull=4", *FAST[1:]], until="scene")
    assert _states(changed) == _all("Completed", _upto("scene"))
    assert _ids(changed)["collision"] != _ids(chain[1])["collision"]


def test_an_edited_retarget_module_recomputes_retarget_and_early_cut_off_keeps_the_rest(shared, chain, monkeypatch):
    """A code change enters the stage's key; the recomputed RobotTrajectory has the same content,
    hence the same id, so the policies and the evaluation after it stay cached."""
    from tasks import caching

    target = caching.PROJECT_ROOT / "gen2real" / "retarget" / "optimizer.py"
    original = caching.read_source
    monkeypatch.setattr(caching, "read_source", lambda p: original(p) + (b"\n# edited\n" if p == target else b""))
    caching.code_closure.cache_clear()
    try:
        again = _run()
    finally:
        caching.code_closure.cache_clear()
    assert _states(again) == {**_all("Cached"), "retarget": "Completed"}
    assert _ids(again) == _ids(chain[1])


@pytest.mark.parametrize("damage", ["delete", "tamper", "cache_record"])
def test_damaged_artifact_or_record_is_recomputed(copied, chain, damage):
    home = copied
    first = chain[1]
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
    if damage == "cache_record":  # every record unreadable: everything recomputes (up to retarget, to keep it short)
        again = _run(until="retarget")
        assert _states(again) == _all("Completed", _upto("retarget"))
    else:  # the same scene content comes back with the same id, so what follows stays cached
        again = _run()
        assert _states(again) == {**_all("Cached"), "scene": "Completed"}
    assert _ids(again)["scene"] == scene_id  # deterministic: the same content, the same id
    assert store.is_intact(scene_id)
    if damage == "tamper":  # the damaged copy is kept aside, not lost
        assert len(list((home.store / ".quarantine").iterdir())) == 1
    assert set(_states(_run(until="retarget")).values()) == {"Cached"}


def test_unknown_object_fails_before_any_stage(prefect_harness, home):
    with pytest.raises(UnknownObjectError, match="closest: 025_mug"):
        _run(object_id="025_mugg")
    assert not any(home.store.glob("??/*"))


def test_a_backend_without_its_weights_fails_before_the_first_stage(prefect_harness, home):
    with pytest.raises(RunCheckError, match=r"stage depth: .*depth\.weights_path") as err:
        _run(overrides=[*FAST, "depth.backend=network"])
    assert err.value.stage == "depth"
    assert not any(home.store.glob("??/*"))  # nothing ran


def test_until_names_a_stage_this_config_runs(prefect_harness, home):
    with pytest.raises(RunCheckError, match="not a stage"):
        _run(until="parsee")
    with pytest.raises(RunCheckError, match=r"stage parse does not run.*parsed"):
        _run(until="parse")  # FAST reads the GroundTruth: no perception


# -- the graph is data: a new stage is one entry plus one task ------------------------------------
def _extended(*extra: Stage, after: str = "scene") -> tuple[Stage, ...]:
    i = stage_names().index(after) + 1
    return (*STAGES[:i], *extra, *STAGES[i:])


def _walk(graph, **kw):
    from prefect import flow

    from flows.per_object import walk

    kw.setdefault("object_id", "025_mug")
    kw.setdefault("profile", "quick")
    kw.setdefault("overrides", FAST)
    return flow(name="gen2real-test-graph")(walk)(graph=graph, **kw)


def test_a_stage_added_to_a_copy_of_the_graph_runs_with_one_entry_and_one_task(shared, chain):
    from tests.flows.stage_fixtures import table_area_task

    graph = _extended(Stage("table_area", table_area_task, {"report": "PerceptionReport"}, config="scene",
                            inputs={"scene": "scene"}, values=("object_id", "seed")))  # fmt: skip
    summary = _walk(graph, until="table_area")
    assert [r["name"] for r in summary["stages"]] == ["collision", "scene", "table_area"]
    assert _states(summary) == {"collision": "Cached", "scene": "Cached", "table_area": "Completed"}
    m = ArtifactStore(shared.store).get(_ids(summary)["table_area"]).manifest
    assert m.stage == "table_area" and m.parents == {"scene": _ids(chain[1])["scene"]}
    assert m.metrics["table_area_m2"] == pytest.approx(0.8 * 0.6)
    assert m.cache_key and m.provenance["code"]
    again = _walk(graph, until="table_area")
    assert _states(again)["table_area"] == "Cached"


def test_a_failing_stage_ends_the_run_with_its_error_and_keeps_what_was_stored(shared, chain):
    from flows.per_object import StageFailedError
    from tests.flows.stage_fixtures import failing_task

    graph = _extended(Stage("boom", failing_task, {"report": "PerceptionReport"}, inputs={"scene": "scene"}))
    with pytest.raises(StageFailedError, match=r"stage boom failed: RuntimeError: the stage broke") as err:
        _walk(graph)
    rows = err.value.summary["stages"]
    assert [r["name"] for r in rows] == ["collision", "scene", "boom"]  # nothing after it started
    assert rows[-1]["state"] == "Failed" and rows[-1]["artifact_id"] is None
    assert [r["state"] for r in rows[:2]] == ["Cached", "Cached"]


def test_two_runs_of_the_same_key_compute_once(prefect_harness, home):
    out: list = [None, None]

    def go(i):
        out[i] = _run(overrides=["collision.max_convex_hull=6", *FAST[1:]], until="scene")

    threads = [threading.Thread(target=go, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=300)
    states = sorted(_states(o)["collision"] for o in out)
    assert states == ["Cached", "Completed"]
    assert _ids(out[0]) == _ids(out[1])


def test_task_logic_through_fn(prefect_harness, home, quick_config):
    from tasks.collision import collision_task
    from tasks.runtime import Runtime
    from tasks.scene import scene_task

    runtime = Runtime.create(home)
    cfg = quick_config.model_copy(
        update={"collision": quick_config.collision.model_copy(update={"method": "convex_hull"})}
    )
    ref = collision_task.fn(object_id="011_banana", config=cfg.collision, runtime=runtime)
    store = runtime.store()
    asset = store.read(ref, CollisionAssetRecord)
    assert asset.object_id == "011_banana" and len(asset.parts) == 1 and asset.mass == 0.066
    scene_ref = scene_task.fn(object_id="011_banana", collision=ref, config=cfg.scene, seed=2, runtime=runtime)
    scene = store.get(scene_ref.id)
    assert set(scene.manifest.files) == {"scene.mcap", "preview.png"}
    assert scene.manifest.metrics["valid_depth_fraction"] > 0.5


def test_each_task_publishes_a_link_and_a_metrics_table(chain):
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import ArtifactFilter, ArtifactFilterKey

    with get_client(sync_client=True) as client:
        for key, kind in [
            ("scene-025-mug", "markdown"),
            ("scene-025-mug-metrics", "table"),
            ("collision-025-mug-metrics", "table"),
            ("retarget-025-mug-metrics", "table"),
            ("retarget-025-mug-retarget", "markdown"),  # the figure's link
            ("evaluate-025-mug-success-rates", "table"),  # not -success: success.png's link has that key
            ("evaluate-025-mug-success", "markdown"),
        ]:
            arts = client.read_artifacts(artifact_filter=ArtifactFilter(key=ArtifactFilterKey(any_=[key])))
            assert arts and arts[0].type == kind, key


def test_retarget_stage_records_its_demo_source_and_reruns_alone(shared, chain):
    base = chain[1]
    store = ArtifactStore(shared.store)
    ids = _ids(base)
    rt = store.get(ids["retarget"])
    m = rt.manifest
    video = base["stages"][NAMES.index("video")]["artifacts"]
    assert m.type == "RobotTrajectory" and m.parents == {"source": video["ground_truth"], "scene": ids["scene"]}
    assert m.metrics["demo_source"] == "ground_truth" and m.provenance["demo_source"] == "ground_truth"
    assert base["demo_source"] == "ground_truth"
    rec = store.read(rt.ref, RobotTrajectoryRecord)
    assert rec.demo_source == "ground_truth" and rec.source_id == video["ground_truth"]
    assert len(m.metrics["tip_error_mm_per_frame"]) == len(rec.times) == m.metrics["frames"]
    assert m.metrics["joint_limit_violation_rad_max"] == 0.0 and m.metrics["coupling_violation_rad_max"] < 1e-12
    assert m.metrics["tip_error_mm_mean"] < 25.0
    assert "retarget.png" in m.files
    upto = _upto("retarget")
    copy = _run(overrides=[*FAST, "retarget.method=copy"], until="retarget")  # the paper's "No Retargeting"
    assert _states(copy) == {**_all("Cached", upto), "retarget": "Completed"}
    cm = store.get(_ids(copy)["retarget"]).manifest
    assert cm.backend == "copy" and cm.metrics["solver_iterations"] == 0
    assert cm.metrics["tip_error_mm_mean"] > m.metrics["tip_error_mm_mean"]
    clean = _run(overrides=[*FAST, "demo_source=ground_truth_clean"], until="retarget")
    assert _states(clean) == {**_all("Cached", upto), "retarget": "Completed"}
    assert store.get(_ids(clean)["retarget"]).manifest.metrics["demo_source"] == "ground_truth_clean"


def test_parsed_demo_source_runs_perception_and_feeds_retargeting(shared):
    from artifacts_schema import McapReader
    from artifacts_schema.perception import InteractionTrajectoryRecord

    overrides = ["collision.method=convex_hull"]  # demo_source defaults to parsed
    summary = _run(overrides=overrides, until="retarget")
    names = ["collision", "scene", "video", "depth", "parse", "align", "perception_quality", "piom", "retarget"]
    assert [s["name"] for s in summary["stages"]] == names and summary["demo_source"] == "parsed"
    assert set(_states(summary).values()) <= {"Completed", "Cached"}
    ids, store = _ids(summary), ArtifactStore(shared.store)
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
    refined = store.get(ids["piom"]).manifest  # stage 5 sits between them
    assert refined.type == "InteractionTrajectory" and refined.parents["interaction"] == ids["align"]
    assert refined.backend == "piom-model" and "piom.png" in refined.files
    assert refined.metrics["mpjpe_mm_before"] == pytest.approx(quality.metrics["mpjpe_world_mm"], rel=0.5)
    rt = store.get(ids["retarget"]).manifest
    assert rt.metrics["demo_source"] == "parsed" and rt.parents["source"] == ids["piom"]
    # `gen2real piom physics`: the step's parts on this refinement; the last is the stage's own output
    from gen2real.config import load_config
    from gen2real.piom.physics_compare import VARIANTS, compare_physics

    rows = compare_physics(store, ids["piom"], load_config("quick", overrides).piom)
    assert [r["variant"] for r in rows] == [*VARIANTS, "GroundTruth"]
    stage_row = rows[len(VARIANTS) - 1]
    assert stage_row["mpjpe_mm"] == pytest.approx(refined.metrics["mpjpe_mm_after"], rel=1e-6)
    assert stage_row["penetration_mm"] == pytest.approx(refined.metrics["penetration_mm_after"], rel=1e-6, abs=1e-9)
    assert rows[0]["mpjpe_mm"] != stage_row["mpjpe_mm"] or rows[0]["penetration_mm"] == 0.0
    with pytest.raises(ValueError, match="not a piom refinement"):
        compare_physics(store, ids["align"], load_config("quick", overrides).piom)
    again = _run(overrides=overrides, until="retarget")
    assert set(_states(again).values()) == {"Cached"}
    off = _run(overrides=[*overrides, "piom.backend=off"], until="retarget")  # the paper's "No PIOM"
    assert "piom" not in _states(off) and _states(off)["retarget"] == "Completed"
    assert store.get(_ids(off)["retarget"]).manifest.parents["source"] == ids["align"]


def test_policy_and_evaluation_stages(shared, chain):
    import pandas as pd

    from artifacts_schema import McapReader
    from artifacts_schema.evaluation import read_eval_info

    summary = chain[1]
    ids = _ids(summary)
    store = ArtifactStore(shared.store)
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
    assert m.parents["absolute_policy"] == ids["policy_absolute"]
    assert m.metrics["demo_source"] == "ground_truth"
    closure = m.metrics["anchor_closure"]  # the demonstration lifts the mug: the anchor was closed on it
    assert closure["grasp_step"] > 0 and set(closure["contact"]) == {"thumb_pitch", "index", "middle", "ring", "pinky"}
    for v in ("residual", "replay", "absolute"):
        assert m.metrics[f"{v}.trials"] == 4 and 0.0 <= m.metrics[f"{v}.success_rate"] <= 1.0
    every = pd.read_parquet(ev.path("trials.parquet"))
    # 4 trials per variant at the default strength, 1 at none and at strong (the quick profile)
    assert every.groupby("strength").size().to_dict() == {"default": 12, "none": 3, "strong": 3}
    df = every[every.strength == "default"]
    assert set(df["variant"]) == {"residual", "replay", "absolute"}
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
