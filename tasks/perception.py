"""Stage 3 and 4 tasks: parse the hand and the object from the video (HandTrajectory,
ObjectTrajectory), align them in the world (InteractionTrajectory); and the evaluation task
that scores the parse against GroundTruth (PerceptionReport)."""

from __future__ import annotations

import json
import math
import time

import numpy as np
from prefect import task

from artifacts_schema import ArtifactRef, GroundTruthRecord, SceneRecord, VideoRecord, current_version
from artifacts_schema.depth import DepthVideoRecord
from artifacts_schema.perception import HandTrajectoryRecord, InteractionTrajectoryRecord, ObjectTrajectoryRecord
from gen2real import __version__
from gen2real.config.schema import AlignConfig, ParseConfig
from gen2real.objects import ObjectCatalog
from gen2real.perception import ALIGN_STAGE_VERSION, PARSE_STAGE_VERSION, QUALITY_STAGE_VERSION
from gen2real.store import ArtifactDraft
from tasks.caching import StageCachePolicy
from tasks.runtime import Runtime
from tasks.ui import Progress, artifact_key, publish


def _finite(metrics: dict) -> dict:
    """NaN never goes into a manifest: a metric without frames to measure on is null."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in metrics.items()}


def _parse_figure(path, rgb, hand_masks, object_masks, keypoints, valid, K, frames: int = 4) -> None:
    """A few frames with the hand mask (red), the object mask (green) and the fitted keypoints."""
    from PIL import Image, ImageDraw

    from artifacts_schema.video import HAND_EDGES

    idx = sorted({round(x) for x in np.linspace(0, len(rgb) - 1, frames)})
    tiles = []
    for i in idx:
        img = rgb[i].astype(np.float32)
        img[hand_masks[i]] = 0.5 * img[hand_masks[i]] + [110, 0, 0]
        img[object_masks[i]] = 0.5 * img[object_masks[i]] + [0, 110, 0]
        im = Image.fromarray(np.clip(img, 0, 255).astype(np.uint8))
        draw = ImageDraw.Draw(im)
        kp = keypoints[i]
        uv = np.stack([K[0, 0] * kp[:, 0] / kp[:, 2] + K[0, 2], K[1, 1] * kp[:, 1] / kp[:, 2] + K[1, 2]], 1)
        colour = (255, 255, 0) if valid[i] else (128, 128, 128)
        for a, b in HAND_EDGES:
            draw.line([tuple(uv[a]), tuple(uv[b])], fill=colour, width=1)
        draw.text((3, 3), f"frame {i}{'' if valid[i] else ' (invalid)'}", fill=(255, 255, 255))
        tiles.append(np.asarray(im))
    Image.fromarray(np.concatenate(tiles, 1)).save(path)


@task(name="parse", cache_policy=StageCachePolicy(stage="parse", version=PARSE_STAGE_VERSION), persist_result=True)
def parse_task(
    object_id: str,
    video: ArtifactRef,
    depth: ArtifactRef,
    config: ParseConfig,
    seed: int,
    runtime: Runtime,
) -> dict[str, ArtifactRef]:
    """Parse the object (the known YCB mesh) and the hand from the video and its metric depth.

    Returns ``{"hand": HandTrajectory, "object": ObjectTrajectory}``, both in camera frames.
    """
    from gen2real.perception.parse import parse_video

    t0 = time.perf_counter()
    store = runtime.store()
    vid = VideoRecord.read_mcap(store.get(video.id).path("video.mcap"))
    dep = DepthVideoRecord.read_mcap(store.get(depth.id).path("depth.mcap"))
    mesh = ObjectCatalog().get(object_id).load_mesh()
    progress = Progress(artifact_key("parse", object_id, "progress"), f"parsing hand and object of {object_id}")
    K = vid.camera.K
    res = parse_video(vid.rgb, dep.depth, K, (mesh.vertices, mesh.faces), config, seed,
                      progress=lambda f: progress.update(100 * f))  # fmt: skip
    obj, hand = res.object, res.hand
    n = len(vid.rgb)
    hand_rec = HandTrajectoryRecord(
        object_id=object_id, video_id=video.id, backend=config.hand.backend, fps=vid.fps, frame="camera",
        global_orient=hand.global_orient, transl=hand.transl, pose=hand.pose, keypoints=hand.keypoints,
        scale=hand.scale, valid=hand.valid, confidence=hand.confidence,
        extra={"method": hand.method, "residual_m": [float(r) if np.isfinite(r) else None for r in hand.residual]},
    )  # fmt: skip
    obj_rec = ObjectTrajectoryRecord(
        object_id=object_id, video_id=video.id, backend=config.object.backend, fps=vid.fps, frame="camera",
        T_object=obj.T_camera_object, valid=obj.valid, fitness=obj.fitness,
        extra={"method": obj.method, "free_space": obj.free_space.tolist()},
    )  # fmt: skip
    parents = {"video": video.id, "depth": depth.id}
    common = dict(stage="parse", stage_version=PARSE_STAGE_VERSION, config=config.model_dump(mode="json"),
                  parents=parents, seed=seed, provenance={"gen2real": __version__, "object_id": object_id})  # fmt: skip
    hand_metrics = {
        "frames": n,
        "valid_fraction": float(hand.valid.mean()),
        "mean_confidence": float(hand.confidence[hand.valid].mean()) if hand.valid.any() else 0.0,
        "mean_residual_mm": float(np.mean(hand.residual[hand.valid]) * 1000) if hand.valid.any() else None,
        "initialisations": hand.method.count("init"),
        "seconds_per_frame": hand.seconds / n,
    }
    with ArtifactDraft(type="HandTrajectory", schema_version=current_version("HandTrajectory"),
                       backend=config.hand.backend, metrics=hand_metrics, **common) as draft:  # fmt: skip
        hand_rec.write_mcap(draft.path("hand_trajectory.mcap"), draft.provenance_fields(), draft.config)
        _parse_figure(draft.path("parse.png"), vid.rgb, res.hand_masks, res.object_masks, hand.keypoints, hand.valid, K)
        draft.timings.update(fit=hand.seconds, total=time.perf_counter() - t0)
        stored_hand = store.put(draft)
    obj_metrics = {
        "frames": n,
        "valid_fraction": float(obj.valid.mean()),
        "mean_fitness": float(obj.fitness[obj.valid].mean()),
        "reregistrations": sum(m.startswith("reregistered") for m in obj.method),
        "seconds_per_frame": obj.seconds / n,
    }
    with ArtifactDraft(type="ObjectTrajectory", schema_version=current_version("ObjectTrajectory"),
                       backend=config.object.backend, metrics=obj_metrics, **common) as draft:  # fmt: skip
        obj_rec.write_mcap(draft.path("object_trajectory.mcap"), draft.provenance_fields(), draft.config)
        draft.timings.update(track=obj.seconds, total=time.perf_counter() - t0)
        stored_obj = store.put(draft)
    progress.update(100.0)
    publish("parse-hand", object_id, stored_hand,
            f"{config.hand.backend}: {hand.valid.mean():.0%} of {n} frames valid, {hand.seconds / n:.2f} s/frame")  # fmt: skip  # noqa: E501
    publish("parse-object", object_id, stored_obj,
            f"{config.object.backend}: {obj.valid.mean():.0%} of {n} frames valid, {obj.seconds / n:.2f} s/frame")  # fmt: skip  # noqa: E501
    return {"hand": stored_hand.ref, "object": stored_obj.ref}


def _align_figure(path, times, T_cam0_cam) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.spatial.transform import Rotation

    fig, ax = plt.subplots(1, 2, figsize=(9, 3.2))
    for k, c in enumerate("rgb"):
        ax[0].plot(times, T_cam0_cam[:, k, 3] * 1000, c, label="xyz"[k])
    ax[0].set(title="camera translation vs first frame (KISS-ICP)", xlabel="s", ylabel="mm")
    ax[0].legend(fontsize=7)
    ax[1].plot(times, np.degrees(Rotation.from_matrix(T_cam0_cam[:, :3, :3]).magnitude()), "k")
    ax[1].set(title="camera rotation vs first frame", xlabel="s", ylabel="deg")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


@task(name="align", cache_policy=StageCachePolicy(stage="align", version=ALIGN_STAGE_VERSION), persist_result=True)
def align_task(
    object_id: str,
    video: ArtifactRef,
    depth: ArtifactRef,
    scene: ArtifactRef,
    hand_trajectory: ArtifactRef,
    object_trajectory: ArtifactRef,
    config: AlignConfig,
    seed: int,
    runtime: Runtime,
) -> ArtifactRef:
    """Hand ICP refinement, camera motion removed (KISS-ICP), hand and object in the world."""
    from gen2real.perception.align import align_interaction

    t0 = time.perf_counter()
    store = runtime.store()
    vid = VideoRecord.read_mcap(store.get(video.id).path("video.mcap"))
    dep = DepthVideoRecord.read_mcap(store.get(depth.id).path("depth.mcap"))
    sc = SceneRecord.read_mcap(store.get(scene.id).path("scene.mcap"))
    h = HandTrajectoryRecord.read_mcap(store.get(hand_trajectory.id).path("hand_trajectory.mcap"))
    o = ObjectTrajectoryRecord.read_mcap(store.get(object_trajectory.id).path("object_trajectory.mcap"))
    mesh = ObjectCatalog().get(object_id).load_mesh()
    progress = Progress(artifact_key("align", object_id, "progress"), f"aligning {object_id} in the world")
    al = align_interaction(vid.rgb, dep.depth, vid.camera.K, sc.T_world_camera, h, o, (mesh.vertices, mesh.faces),
                           config, seed, progress=lambda f: progress.update(100 * f))  # fmt: skip
    times = np.arange(len(vid.rgb)) / vid.fps
    hand_w = HandTrajectoryRecord(
        object_id=object_id, video_id=video.id, backend=h.backend, fps=vid.fps, frame="world",
        global_orient=al.hand_orient, transl=al.hand_transl, pose=h.pose, keypoints=al.hand_keypoints,
        scale=h.scale, valid=h.valid, confidence=h.confidence, extra={},
    )  # fmt: skip
    obj_w = ObjectTrajectoryRecord(object_id=object_id, video_id=video.id, backend=o.backend, fps=vid.fps,
                                   frame="world", T_object=al.T_world_object, valid=o.valid, fitness=o.fitness)  # fmt: skip  # noqa: E501
    cam_t = np.linalg.norm(al.camera.T_cam0_cam[:, :3, 3], axis=1)
    alignment = {"hand_icp": al.icp, "camera_translation_mm_final": float(cam_t[-1] * 1000),
                 "camera_mode": config.camera.mode}  # fmt: skip
    record = InteractionTrajectoryRecord(
        object_id=object_id, video_id=video.id, backend="parsed", fps=vid.fps, times=times, hand=hand_w,
        object=obj_w, T_world_camera=al.T_world_camera, hand_points=tuple(al.hand_points),
        object_points=tuple(al.object_points), alignment=alignment,
    )  # fmt: skip
    n = len(times)
    from scipy.spatial.transform import Rotation

    metrics = {
        "frames": n,
        "hand_valid_fraction": float(h.valid.mean()),
        "object_valid_fraction": float(o.valid.mean()),
        "hand_icp_frames": al.icp["frames_corrected"],
        "hand_icp_mean_gain_mm": al.icp["mean_gain_mm"],
        "camera_translation_mm_max": float(cam_t.max() * 1000),
        "camera_rotation_deg_max": float(np.degrees(Rotation.from_matrix(al.camera.T_cam0_cam[:, :3, :3]).magnitude()).max()),  # noqa: E501
        "seconds_per_frame": al.seconds["total"] / n,
    }  # fmt: skip
    with ArtifactDraft(
        type="InteractionTrajectory", schema_version=current_version("InteractionTrajectory"), stage="align",
        stage_version=ALIGN_STAGE_VERSION, backend=f"kiss-icp-{config.camera.mode}",
        config=config.model_dump(mode="json"),
        parents={"video": video.id, "depth": depth.id, "scene": scene.id, "hand": hand_trajectory.id, "object": object_trajectory.id},  # noqa: E501
        seed=seed, metrics=metrics, provenance={"gen2real": __version__, "object_id": object_id},
    ) as draft:  # fmt: skip
        record.write_mcap(draft.path("interaction.mcap"), draft.provenance_fields(), draft.config)
        _align_figure(draft.path("camera_motion.png"), times, al.camera.T_cam0_cam)
        draft.timings.update(**al.seconds, task=time.perf_counter() - t0)
        stored = store.put(draft)
    progress.update(100.0)
    publish("align", object_id, stored,
            f"camera moved {metrics['camera_translation_mm_max']:.1f} mm / {metrics['camera_rotation_deg_max']:.2f}° "
            f"(removed); hand ICP corrected {al.icp['frames_corrected']} of {n} frames")  # fmt: skip
    return stored.ref


@task(
    name="perception-quality",
    cache_policy=StageCachePolicy(stage="perception_quality", version=QUALITY_STAGE_VERSION),
    persist_result=True,
)
def perception_quality_task(
    object_id: str,
    interaction: ArtifactRef,
    ground_truth: ArtifactRef,
    seed: int,
    runtime: Runtime,
) -> ArtifactRef:
    """MPJPE, ADD-S, Fréchet distance and jerk of the parsed trajectory against GroundTruth
    (evaluation only: nothing downstream reads this)."""
    from gen2real.perception.object_track import sample_model
    from gen2real.perception.quality import perception_quality, quality_figure

    t0 = time.perf_counter()
    store = runtime.store()
    it = InteractionTrajectoryRecord.read_mcap(store.get(interaction.id).path("interaction.mcap"))
    gt = GroundTruthRecord.read_mcap(store.get(ground_truth.id).path("ground_truth.mcap"))
    if len(gt.times) != len(it.times):
        raise ValueError(f"GroundTruth has {len(gt.times)} frames, the parsed trajectory {len(it.times)}")
    mesh = ObjectCatalog().get(object_id).load_mesh()
    model_pts, _ = sample_model(mesh.vertices, mesh.faces, 2000, seed)
    q = perception_quality(it.hand.keypoints, it.hand.valid, it.T_world_object, it.object.valid,
                           gt.hand_rendered.keypoints, gt.T_world_object_rendered, model_pts, it.T_world_camera,
                           gt.T_world_camera)  # fmt: skip
    per_frame = q.pop("per_frame")
    metrics = _finite({**q, "defects_on": any(float(v) > 0 for v in gt.defects.values())})
    with ArtifactDraft(
        type="PerceptionReport", schema_version=current_version("PerceptionReport"), stage="perception_quality",
        stage_version=QUALITY_STAGE_VERSION, backend="ground-truth", config={},
        parents={"interaction": interaction.id, "ground_truth": ground_truth.id}, seed=seed, metrics=metrics,
        provenance={"gen2real": __version__, "object_id": object_id},
    ) as draft:  # fmt: skip
        draft.path("per_frame.json").write_text(json.dumps(per_frame))
        quality_figure(draft.path("quality.png"), it.times, it.hand.transl, gt.hand_rendered.transl,
                       np.asarray(per_frame["object_centroid"]), np.asarray(per_frame["gt_object_centroid"]),
                       per_frame["mpjpe_mm"],
                       per_frame["add_s_mm"], it.hand.valid, it.object.valid,
                       f"{object_id}: parsed vs GroundTruth")  # fmt: skip
        draft.timings["total"] = time.perf_counter() - t0
        stored = store.put(draft)
    publish("perception-quality", object_id, stored,
            f"MPJPE {metrics['mpjpe_world_mm']} mm (root-relative {metrics['mpjpe_root_relative_mm']}), "
            f"ADD-S {metrics['add_s_mm']} mm, FD hand / object {metrics['fd_hand_mm']} / {metrics['fd_object_mm']} mm")  # fmt: skip  # noqa: E501
    return stored.ref
