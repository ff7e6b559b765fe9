"""Stage 1 task: the hand-object video (and, from the synthetic backend, its GroundTruth)."""

from __future__ import annotations

import time

from prefect import task

from artifacts_schema import (
    ArtifactRef,
    CollisionAssetRecord,
    GroundTruthRecord,
    HandTrack,
    SceneRecord,
    VideoRecord,
    current_version,
)
from gen2real import __version__
from gen2real.config.schema import SceneConfig, VideoConfig
from gen2real.demo import VIDEO_STAGE_VERSION
from gen2real.demo.contact_sheet import save_contact_sheet
from gen2real.demo.language import GraspStrategy
from gen2real.objects import ObjectCatalog
from gen2real.store import ArtifactDraft
from tasks.caching import StageCachePolicy
from tasks.runtime import Runtime
from tasks.ui import Progress, artifact_key, publish


def _keypoints(model, motion):
    import numpy as np
    import torch

    with torch.no_grad():
        to = lambda x: torch.as_tensor(np.asarray(x), dtype=torch.float64)  # noqa: E731
        return model(to(motion.global_orient), to(motion.pose), to(motion.transl), with_points=False).keypoints.numpy()


@task(
    name="video",
    cache_policy=StageCachePolicy(stage="video", version=VIDEO_STAGE_VERSION),
    persist_result=True,
)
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
    import torch

    from gen2real.hand import HandModel

    t0 = time.perf_counter()
    store = runtime.store()
    sc = store.get(scene.id)
    rec = SceneRecord.read_mcap(sc.path("scene.mcap"))
    info = ObjectCatalog().get(object_id)
    progress = Progress(artifact_key("video", object_id, "progress"), f"video of {object_id}")
    if config.backend == "kling":
        from gen2real.demo.kling import KlingClient

        prompt = instruction or f"a human hand picks up the {info.name}"
        frames, fps = KlingClient.from_env(config.kling).generate(rec.rgb, prompt)
        demo = None
    else:
        from gen2real.demo.synthetic import make_demonstration

        chosen = GraspStrategy.from_dict(strategy)
        collision = store.get(rec.collision_asset_id)
        parts = CollisionAssetRecord.read_mcap(collision.path("collision.mcap")).parts
        mesh = info.load_mesh()
        demo = make_demonstration(
            chosen,
            (mesh.vertices, mesh.faces),
            parts,
            rec.T_world_object,
            rec.T_world_camera,
            scene_config,
            config,
            seed,
        )
        frames, fps = demo.rgb, config.fps
    progress.update(70.0)
    t_compute = time.perf_counter() - t0
    common = dict(
        stage="video",
        stage_version=VIDEO_STAGE_VERSION,
        backend=config.backend,
        config=config.model_dump(mode="json"),
        seed=seed,
        provenance={"gen2real": __version__, "object_id": object_id, "instruction": instruction},
    )
    video = VideoRecord(
        object_id=object_id,
        scene_id=scene.id,
        backend=config.backend,
        instruction=instruction,
        fps=fps or config.fps,
        rgb=frames,
        camera=rec.camera,
        T_world_camera=rec.T_world_camera,
    )
    metrics = {"frames": len(frames), "fps": video.fps, **(demo.metrics if demo else {})}
    with ArtifactDraft(
        type="Video",
        schema_version=current_version("Video"),
        parents={"scene": scene.id},
        metrics=metrics,
        **common,
    ) as draft:
        video.write_mcap(draft.path("video.mcap"), draft.provenance_fields(), draft.config)
        save_contact_sheet(frames, draft.path("contact_sheet.png"))
        draft.timings.update(compute=t_compute, total=time.perf_counter() - t0)
        stored_video = store.put(draft)
    out = {"video": stored_video.ref}
    if demo is not None:
        hand = HandModel(n_points=config.hand_points, dtype=torch.float64)
        gt = GroundTruthRecord(
            object_id=object_id, video_id=stored_video.id, fps=config.fps, times=demo.clean.times,
            hand_clean=HandTrack(demo.clean.global_orient, demo.clean.transl, demo.clean.pose,
                                 _keypoints(hand, demo.clean)),
            hand_rendered=HandTrack(demo.rendered.global_orient, demo.rendered.transl, demo.rendered.pose,
                                    _keypoints(hand, demo.rendered)),
            T_world_object_clean=demo.clean.T_world_object, T_world_object_rendered=demo.rendered.T_world_object,
            T_world_camera=demo.camera_poses, object_scale=demo.object_scale, grasped=demo.clean.grasped,
            phase=demo.clean.phase, depth=demo.depth, strategy=demo.grasp.strategy.as_dict(),
            grasp={"metrics": demo.grasp.metrics, "global_orient": demo.grasp.global_orient,
                   "transl": demo.grasp.transl, "pose": demo.grasp.pose},
            shape={"scale": 1.0, "finger_scale": [1.0] * 5}, defects=config.defects.model_dump(mode="json"),
        )  # fmt: skip
        with ArtifactDraft(
            type="GroundTruth",
            schema_version=current_version("GroundTruth"),
            parents={"scene": scene.id, "video": stored_video.id},
            metrics=demo.metrics,
            **common,
        ) as draft:
            gt.write_mcap(draft.path("ground_truth.mcap"), draft.provenance_fields(), draft.config)
            draft.timings.update(total=time.perf_counter() - t0)
            stored_gt = store.put(draft)
        out["ground_truth"] = stored_gt.ref
    progress.update(100.0)
    publish("video", object_id, stored_video, f"{len(frames)} frames at {config.fps:g} fps (`contact_sheet.png`).")
    return out
