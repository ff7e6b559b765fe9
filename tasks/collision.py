"""Stage 0a: the object's collision asset (convex decomposition), stored as a CollisionAsset."""

from __future__ import annotations

from artifacts_schema import ArtifactRef
from gen2real.config.schema import CollisionConfig
from gen2real.objects import ObjectCatalog
from gen2real.objects.collision import COLLISION_STAGE_VERSION, build_collision_asset
from tasks.runtime import Runtime
from tasks.stage import current_run, stage_task


@stage_task("collision", COLLISION_STAGE_VERSION)
def collision_task(object_id: str, config: CollisionConfig, runtime: Runtime) -> ArtifactRef:
    """Convex decomposition of ``object_id``'s YCB mesh."""
    run = current_run()
    progress = run.progress(description=f"convex decomposition of {object_id}")
    record, metrics = build_collision_asset(ObjectCatalog().get(object_id), config)
    progress.update(90.0)
    with run.draft("CollisionAsset", backend=config.method, metrics=metrics) as draft:
        run.write(draft, record)
        stored = run.put(draft, f"{metrics['parts']} convex parts ({config.method}).")
    progress.update(100.0)
    return stored.ref
