"""Stage 1: the hand-object video (Video) and, from the synthetic backend, its GroundTruth."""

from __future__ import annotations

from artifacts_schema import ArtifactRef, CollisionAssetRecord, SceneRecord, VideoRecord
from gen2real.config.schema import SceneConfig, VideoConfig
from gen2real.demo import VIDEO_STAGE_VERSION
from gen2real.demo.contact_sheet import save_contact_sheet
from gen2real.demo.ground_truth import ground_truth_record
from gen2real.demo.language import GraspStrategy
from gen2real.objects import ObjectCatalog
from tasks.runtime import Runtime
from tasks.stage import current_run, stage_task


def strategy_metrics(strategy: dict) -> dict[str, str]:
    """The chosen strategy as the Video manifest's metrics show it (the run summary shows the same)."""
    return {
        f"strategy_{k}" if k != "name" else "strategy": v
        for k, v in GraspStrategy.from_dict(strategy).summary().items()
    }


@stage_task("video", VIDEO_STAGE_VERSION)
def video_task(
    object_id: str,
    instruction: str | None,
    strategy: dict,
    scene: ArtifactRef,
    config: VideoConfig,
    scene_config: SceneConfig,
    seed: int,
    runtime: Runtime,
) -> dict[str, ArtifactRef]:
    """Generate the video from the Scene's first frame and the instruction.

    ``strategy`` is the grasp strategy the instruction chose (``GraspStrategy.as_dict()``),
    passed in so that editing ``configs/grasps.yaml`` changes the cache key.

    Returns ``{"video": ref}``, plus ``"ground_truth"`` from the synthetic backend.
    """
    run = current_run()
    rec = run.read(scene, SceneRecord)
    info = ObjectCatalog().get(object_id)
    progress = run.progress(description=f"video of {object_id}")
    demo = None
    if config.backend == "kling":
        from gen2real.demo.kling import KlingClient

        prompt = instruction or f"a human hand picks up the {info.name}"
        frames, fps = KlingClient.from_env(config.kling).generate(rec.rgb, prompt)
    else:
        from gen2real.demo.synthetic import make_demonstration

        parts = run.store.read(rec.collision_asset_id, CollisionAssetRecord).parts
        mesh = info.load_mesh()
        demo = make_demonstration(GraspStrategy.from_dict(strategy), (mesh.vertices, mesh.faces), parts,
                                  rec.T_world_object, rec.T_world_camera, scene_config, config, seed)  # fmt: skip
        frames, fps = demo.rgb, config.fps
    progress.update(70.0)
    video = VideoRecord(object_id=object_id, scene_id=scene.id, backend=config.backend, instruction=instruction,
                        fps=fps or config.fps, rgb=frames, camera=rec.camera,
                        T_world_camera=rec.T_world_camera)  # fmt: skip
    metrics = {"frames": len(frames), "fps": video.fps, **strategy_metrics(strategy), **(demo.metrics if demo else {})}
    provenance = {"instruction": instruction}
    with run.draft("Video", backend=config.backend, metrics=metrics, provenance=provenance) as draft:
        run.write(draft, video)
        save_contact_sheet(frames, draft.path("contact_sheet.png"))
        stored_video = run.put(draft, f"{len(frames)} frames at {video.fps:g} fps (`contact_sheet.png`).")
    out = {"video": stored_video.ref}
    if demo is not None:
        gt = ground_truth_record(demo, object_id, stored_video.id, config)
        with run.draft("GroundTruth", backend=config.backend, metrics=demo.metrics,
                       parents={"video": stored_video.id}, provenance=provenance) as draft:  # fmt: skip
            run.write(draft, gt)
            out["ground_truth"] = run.put(draft, "the demonstrator's clean and rendered trajectories",
                                          name="ground-truth").ref  # fmt: skip
    progress.update(100.0)
    return out
