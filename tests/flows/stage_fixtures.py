"""Stage tasks written for the stage-graph tests: what a new stage adds (one thin task)."""

from __future__ import annotations

import json

from artifacts_schema import ArtifactRef, SceneRecord
from gen2real.config.schema import SceneConfig
from tasks.runtime import Runtime
from tasks.stage import current_run, stage_task


@stage_task("table_area", "1")
def table_area_task(
    object_id: str, scene: ArtifactRef, config: SceneConfig, seed: int, runtime: Runtime
) -> ArtifactRef:
    """The table top's area (m²) and the scene's image size, as a small report."""
    run = current_run()
    rec = run.read(scene, SceneRecord)
    area = float(config.table.size[0] * config.table.size[1])
    with run.draft("PerceptionReport", backend="test", metrics={"table_area_m2": area}) as draft:
        draft.path("report.json").write_text(json.dumps({"area": area, "image": list(rec.rgb.shape)}))
        return run.put(draft, f"table top {area:.2f} m²").ref


@stage_task("boom", "1")
def failing_task(scene: ArtifactRef, runtime: Runtime) -> ArtifactRef:
    raise RuntimeError("the stage broke")
