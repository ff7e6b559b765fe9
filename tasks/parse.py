"""Stage 3: the hand (HandTrajectory) and the object (ObjectTrajectory) parsed from the video
and its metric depth, both in camera frames."""

from __future__ import annotations

import numpy as np

from artifacts_schema import ArtifactRef, VideoRecord
from artifacts_schema.depth import DepthVideoRecord
from artifacts_schema.perception import HandTrajectoryRecord, ObjectTrajectoryRecord
from gen2real.config.schema import ParseConfig
from gen2real.objects import ObjectCatalog
from gen2real.perception import PARSE_STAGE_VERSION
from gen2real.perception.figures import parse_figure
from gen2real.perception.parse import parse_metrics, parse_video
from tasks.runtime import Runtime
from tasks.stage import current_run, stage_task


@stage_task("parse", PARSE_STAGE_VERSION)
def parse_task(
    object_id: str,
    video: ArtifactRef,
    depth: ArtifactRef,
    config: ParseConfig,
    seed: int,
    runtime: Runtime,
) -> dict[str, ArtifactRef]:
    """Parse the object (the known YCB mesh) and the hand from the video and its metric depth.

    Returns ``{"hand": HandTrajectory, "object": ObjectTrajectory}``.
    """
    run = current_run()
    vid = run.read(video, VideoRecord)
    dep = run.read(depth, DepthVideoRecord)
    mesh = ObjectCatalog().get(object_id).load_mesh()
    progress = run.progress(description=f"parsing hand and object of {object_id}")
    res = parse_video(vid.rgb, dep.depth, vid.camera.K, (mesh.vertices, mesh.faces), config, seed,
                      progress=lambda f: progress.update(100 * f), fps=vid.fps)  # fmt: skip
    hand, obj, n = res.hand, res.object, len(vid.rgb)
    hand_metrics, obj_metrics = parse_metrics(res, n)
    ids = {"object_id": object_id, "video_id": video.id}
    hand_extra = {"method": hand.method, "residual_m": [float(r) if np.isfinite(r) else None for r in hand.residual]}
    obj_extra = {"method": obj.method, "free_space": obj.free_space.tolist()}
    hand_rec = HandTrajectoryRecord.from_trajectory(
        hand.trajectory, **ids, backend=config.hand.backend, extra=hand_extra
    )
    obj_rec = ObjectTrajectoryRecord.from_trajectory(
        obj.trajectory, **ids, backend=config.object.backend, extra=obj_extra
    )
    with run.draft("HandTrajectory", backend=config.hand.backend, metrics=hand_metrics) as draft:
        run.write(draft, hand_rec)
        parse_figure(draft.path("parse.png"), vid.rgb, res.hand_masks, res.object_masks, hand_rec.keypoints,
                     hand_rec.valid, vid.camera.K)  # fmt: skip
        draft.timings["fit"] = hand.seconds
        stored_hand = run.put(draft, f"{config.hand.backend}: {hand_rec.valid.mean():.0%} of {n} frames valid, "
                              f"{hand.seconds / n:.2f} s/frame", name="parse-hand")  # fmt: skip
    with run.draft("ObjectTrajectory", backend=config.object.backend, metrics=obj_metrics) as draft:
        run.write(draft, obj_rec)
        draft.timings["track"] = obj.seconds
        stored_obj = run.put(draft, f"{config.object.backend}: {obj_rec.valid.mean():.0%} of {n} frames valid, "
                             f"{obj.seconds / n:.2f} s/frame", name="parse-object")  # fmt: skip
    progress.update(100.0)
    return {"hand": stored_hand.ref, "object": stored_obj.ref}
