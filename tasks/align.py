"""Stage 4: hand ICP refinement, camera motion removed (KISS-ICP), hand and object in the world
(InteractionTrajectory)."""

from __future__ import annotations

from artifacts_schema import ArtifactRef, SceneRecord, VideoRecord
from artifacts_schema.depth import DepthVideoRecord
from artifacts_schema.perception import HandTrajectoryRecord, InteractionTrajectoryRecord, ObjectTrajectoryRecord
from gen2real.config.schema import AlignConfig
from gen2real.objects import ObjectCatalog
from gen2real.perception import ALIGN_STAGE_VERSION
from gen2real.perception.align import align_interaction, align_metrics
from gen2real.perception.figures import camera_motion_figure
from tasks.runtime import Runtime
from tasks.stage import current_run, stage_task


@stage_task("align", ALIGN_STAGE_VERSION)
def align_task(
    object_id: str,
    video: ArtifactRef,
    depth: ArtifactRef,
    scene: ArtifactRef,
    hand: ArtifactRef,
    object: ArtifactRef,
    config: AlignConfig,
    seed: int,
    runtime: Runtime,
) -> ArtifactRef:
    """The parsed ``hand`` and ``object`` trajectories of ``video`` put in the Scene's world frame."""
    run = current_run()
    vid = run.read(video, VideoRecord)
    dep = run.read(depth, DepthVideoRecord)
    sc = run.read(scene, SceneRecord)
    h = run.read(hand, HandTrajectoryRecord)
    o = run.read(object, ObjectTrajectoryRecord)
    mesh = ObjectCatalog().get(object_id).load_mesh()
    progress = run.progress(description=f"aligning {object_id} in the world")
    al = align_interaction(vid.rgb, dep.depth, vid.camera.K, sc.T_world_camera, h, o, (mesh.vertices, mesh.faces),
                           config, seed, progress=lambda f: progress.update(100 * f))  # fmt: skip
    metrics = align_metrics(al)
    alignment = {"hand_icp": al.icp, "camera_translation_mm_final": metrics["camera_translation_mm_final"],
                 "camera_mode": config.camera.mode, "object_fill": list(al.object_fill)}  # fmt: skip
    record = InteractionTrajectoryRecord.from_trajectories(
        al.hand, al.object, object_id=object_id, video_id=video.id, backend="parsed", hand_backend=h.backend,
        object_backend=o.backend, T_world_camera=al.T_world_camera, hand_points=al.hand_points,
        object_points=al.object_points, alignment=alignment,
    )  # fmt: skip
    with run.draft("InteractionTrajectory", backend=f"kiss-icp-{config.camera.mode}", metrics=metrics) as draft:
        run.write(draft, record)
        camera_motion_figure(draft.path("camera_motion.png"), record.times, al.camera.T_cam0_cam)
        draft.timings.update(**al.seconds)
        stored = run.put(draft, f"camera moved {metrics['camera_translation_mm_max']:.1f} mm / "
                         f"{metrics['camera_rotation_deg_max']:.2f}° (removed); hand ICP corrected "
                         f"{al.icp['frames_corrected']} of {al.hand.frames} frames")  # fmt: skip
    progress.update(100.0)
    return stored.ref
