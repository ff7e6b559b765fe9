"""Stage 2 task: metric depth for the video."""

from __future__ import annotations

import time

import numpy as np
from prefect import task

from artifacts_schema import ArtifactRef, GroundTruthRecord, SceneRecord, VideoRecord, current_version
from artifacts_schema.depth import DepthVideoRecord
from gen2real import __version__
from gen2real.config.schema import DepthConfig
from gen2real.depth import DEPTH_STAGE_VERSION
from gen2real.depth.align import align_depth, depth_metrics
from gen2real.errors import MissingResourceError
from gen2real.scene.preview import depth_colormap
from gen2real.store import ArtifactDraft
from tasks.caching import StageCachePolicy
from tasks.runtime import Runtime
from tasks.ui import publish


@task(
    name="depth",
    cache_policy=StageCachePolicy(stage="depth", version=DEPTH_STAGE_VERSION),
    persist_result=True,
)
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
    t0 = time.perf_counter()
    store = runtime.store()
    vid = VideoRecord.read_mcap(store.get(video.id).path("video.mcap"))
    sc = SceneRecord.read_mcap(store.get(scene.id).path("scene.mcap"))
    gt = None
    if ground_truth is not None:
        gt = GroundTruthRecord.read_mcap(store.get(ground_truth.id).path("ground_truth.mcap"))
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
    record = DepthVideoRecord(
        video_id=video.id,
        backend=config.backend,
        simulated=config.backend == "mono-sim",
        fps=vid.fps,
        depth=depth,
        camera=vid.camera,
        alignment=alignment,
    )
    parents = {"video": video.id, "scene": scene.id}
    if gt is not None:
        parents["ground_truth"] = ground_truth.id
    with ArtifactDraft(
        type="DepthVideo",
        schema_version=current_version("DepthVideo"),
        stage="depth",
        stage_version=DEPTH_STAGE_VERSION,
        backend=config.backend,
        config=config.model_dump(mode="json"),
        parents=parents,
        seed=seed,
        metrics=metrics,
        provenance={
            "gen2real": __version__,
            "object_id": vid.object_id,
            "simulated": config.backend == "mono-sim",
        },
    ) as draft:
        record.write_mcap(draft.path("depth.mcap"), draft.provenance_fields(), draft.config)
        from gen2real.demo.contact_sheet import save_contact_sheet

        save_contact_sheet(np.stack([depth_colormap(d) for d in depth]), draft.path("depth_colormap.png"))
        draft.timings["total"] = time.perf_counter() - t0
        stored = store.put(draft)
    publish(
        "depth",
        vid.object_id,
        stored,
        f"{config.backend} depth, AbsRel {metrics.get('abs_rel', float('nan')):.3f}",
    )
    return stored.ref
