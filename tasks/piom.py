"""Stage 5: the parsed InteractionTrajectory refined by PIOM (or by the paper's constant offset)."""

from __future__ import annotations

from artifacts_schema import ArtifactRef, CollisionAssetRecord, GroundTruthRecord, SceneRecord
from artifacts_schema.perception import InteractionTrajectoryRecord
from gen2real.config.schema import PIOMConfig
from gen2real.objects import ObjectCatalog
from gen2real.piom import PIOM_STAGE_VERSION
from gen2real.piom.stage import refine_interaction
from tasks.runtime import Runtime
from tasks.stage import current_run, stage_task


@stage_task("piom", PIOM_STAGE_VERSION)
def piom_task(
    object_id: str,
    interaction: ArtifactRef,
    scene: ArtifactRef,
    ground_truth: ArtifactRef | None,
    config: PIOMConfig,
    seed: int,
    runtime: Runtime,
) -> ArtifactRef:
    """Refine the parsed ``interaction`` with ``config.backend``. The object's collision parts (from
    ``scene``) give the signed distance of the offset backend and of the penetration metrics;
    ``ground_truth``, when the video has one, is only drawn beside the result and scored against
    (it never enters the refined trajectory)."""
    run = current_run()
    it = run.read(interaction, InteractionTrajectoryRecord)
    sc = run.read(scene, SceneRecord)
    parts = run.store.read(sc.collision_asset_id, CollisionAssetRecord).parts
    gt = run.read(ground_truth, GroundTruthRecord) if ground_truth is not None else None
    mesh = ObjectCatalog().get(object_id).load_mesh()
    progress = run.progress(description=f"PIOM ({config.backend}) on {object_id}")
    out = refine_interaction(
        it, (mesh.vertices, mesh.faces), parts, config, run.store, gt, seed, progress=lambda f: progress.update(100 * f)
    )
    with run.draft(
        "InteractionTrajectory",
        backend=f"piom-{config.backend}",
        metrics=out.metrics,
        provenance={"piom_weights": out.weights_id},
    ) as draft:
        run.write(draft, out.record)
        out.figure(draft.path("piom.png"))
        draft.timings.update(out.seconds)
        m = out.metrics
        summary = (
            f"{config.backend}: penetration {m['penetration_mm_before']:.1f} → {m['penetration_mm_after']:.1f} mm, "
            f"hand jerk {m['hand_jerk_mm_before']:.2f} → {m['hand_jerk_mm_after']:.2f} mm/frame³"
        )
        if m.get("mpjpe_mm_before") is not None:
            summary += f"; MPJPE vs GroundTruth {m['mpjpe_mm_before']:.1f} → {m['mpjpe_mm_after']:.1f} mm"
        stored = run.put(draft, summary + " (`piom.png`)")
    progress.update(100.0)
    return stored.ref
