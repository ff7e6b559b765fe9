"""Stage 2: metric depth for the video (DepthVideo)."""

from __future__ import annotations

import numpy as np

from artifacts_schema import ArtifactRef, GroundTruthRecord, SceneRecord, VideoRecord
from artifacts_schema.depth import DepthVideoRecord
from gen2real.config.schema import DepthConfig
from gen2real.demo.contact_sheet import save_contact_sheet
from gen2real.depth import DEPTH_STAGE_VERSION
from gen2real.depth.align import align_depth, depth_metrics
from gen2real.errors import MissingResourceError
from gen2real.scene.preview import depth_colormap
from tasks.runtime import Runtime
from tasks.stage import current_run, stage_task


@stage_task("depth", DEPTH_STAGE_VERSION)
def depth_task(
    video: ArtifactRef,
    scene: ArtifactRef,
    config: DepthConfig,
    seed: int,
    runtime: Runtime,
    ground_truth: ArtifactRef | None = None,
) -> ArtifactRef:
    """Relative depth (emulated or from a network), aligned to the Scene's metric first frame.

    ``ground_truth`` is read by ``mono-sim`` (it degrades the rendered depth, as DESIGN.md
    allows) and, when given, to record AbsRel and δ<1.25 in the manifest.
    """
    run = current_run()
    vid = run.read(video, VideoRecord)
    sc = run.read(scene, SceneRecord)
    gt = run.read(ground_truth, GroundTruthRecord) if ground_truth is not None else None
    if config.backend == "mono-sim":
        if gt is None:
            raise MissingResourceError(
                "depth.backend=mono-sim emulates a network from the rendered depth, which only the synthetic "
                "video backend provides; for other videos set depth.backend=network and depth.weights_path"
            )
        from gen2real.depth.mono_sim import emulate_network_depth

        relative, planted = emulate_network_depth(gt.depth, config.mono_sim, seed)
    else:
        from gen2real.depth.network import DepthNetwork

        relative, planted = DepthNetwork(config.weights_path).predict(vid.rgb), {}
    depth, alignment = align_depth(relative, sc.depth, config.align, seed, K=vid.camera.K)
    metrics: dict = {
        "frames": len(depth),
        "alignment_scale": alignment["scale"],
        "alignment_shift": alignment["shift"],
        "alignment_inliers": alignment["inlier_fraction"],
    }
    if planted:
        metrics.update(planted_scale=planted["scale"], planted_shift=planted["shift"])
    if gt is not None:
        m = depth_metrics(depth, gt.depth)
        metrics.update(abs_rel=m["abs_rel"], delta_1_25=m["delta_1_25"])
    simulated = config.backend == "mono-sim"
    record = DepthVideoRecord(video_id=video.id, backend=config.backend, simulated=simulated, fps=vid.fps,
                              depth=depth, camera=vid.camera, alignment=alignment)  # fmt: skip
    with run.draft(
        "DepthVideo",
        backend=config.backend,
        metrics=metrics,
        provenance={"simulated": simulated, "object_id": vid.object_id},
    ) as draft:
        run.write(draft, record)
        save_contact_sheet(np.stack([depth_colormap(d) for d in depth]), draft.path("depth_colormap.png"))
        stored = run.put(draft, f"{config.backend} depth, AbsRel {metrics.get('abs_rel', float('nan')):.3f}")
    return stored.ref
