"""Evaluation of stages 3-4: the parsed trajectory scored against GroundTruth (PerceptionReport).
Nothing downstream reads it."""

from __future__ import annotations

import json

from artifacts_schema import ArtifactRef, GroundTruthRecord
from artifacts_schema.perception import InteractionTrajectoryRecord
from gen2real.objects import ObjectCatalog
from gen2real.perception import QUALITY_STAGE_VERSION
from gen2real.perception.quality import report_against_ground_truth
from tasks.runtime import Runtime
from tasks.stage import current_run, stage_task


@stage_task("perception_quality", QUALITY_STAGE_VERSION)
def perception_quality_task(
    object_id: str, interaction: ArtifactRef, ground_truth: ArtifactRef, seed: int, runtime: Runtime
) -> ArtifactRef:
    """MPJPE, ADD-S, Fréchet distance and jerk of ``interaction`` against ``ground_truth``."""
    run = current_run()
    it = run.read(interaction, InteractionTrajectoryRecord)
    gt = run.read(ground_truth, GroundTruthRecord)
    mesh = ObjectCatalog().get(object_id).load_mesh()
    with run.draft("PerceptionReport", backend="ground-truth") as draft:
        metrics, per_frame = report_against_ground_truth(it, gt, (mesh.vertices, mesh.faces), seed,
                                                         figure=draft.path("quality.png"))  # fmt: skip
        draft.metrics.update(metrics)
        draft.path("per_frame.json").write_text(json.dumps(per_frame))
        stored = run.put(draft, f"MPJPE {metrics['mpjpe_world_mm']} mm (root-relative "
                         f"{metrics['mpjpe_root_relative_mm']}), ADD-S {metrics['add_s_mm']} mm, FD hand / object "
                         f"{metrics['fd_hand_mm']} / {metrics['fd_object_mm']} mm")  # fmt: skip
    return stored.ref
