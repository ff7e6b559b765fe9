"""The clean pretraining sequence of PIOM (run by ``flows/piom.py``): the synthetic demonstrator's
plan for one (object, strategy, seed), not rendered.

A module of its own so that its cache key's code is only what it runs (the demonstrator, the
scene, the records): a change to PIOM's model, losses or training leaves every stored sequence
valid (in ``tasks/piom_data.py`` it re-keyed all of them, and a 128-sequence set took 38 min).
"""

from __future__ import annotations

from artifacts_schema import ArtifactRef, CollisionAssetRecord, SceneRecord
from artifacts_schema.piom import PIOMSequenceRecord
from gen2real.config.schema import VideoConfig
from gen2real.objects import ObjectCatalog
from gen2real.piom import PIOM_STAGE_VERSION
from tasks.runtime import Runtime
from tasks.stage import current_run, stage_task


@stage_task("piom_clean", PIOM_STAGE_VERSION)
def piom_clean_task(
    object_id: str, strategy: dict, scene: ArtifactRef, config: VideoConfig, seed: int, runtime: Runtime
) -> ArtifactRef:
    """The demonstrator's clean plan for ``strategy`` on the Scene's object (PIOMSequence), not rendered."""
    from gen2real.demo.language import GraspStrategy
    from gen2real.demo.synthetic import plan_demonstration

    run = current_run()
    sc = run.read(scene, SceneRecord)
    parts = run.store.read(sc.collision_asset_id, CollisionAssetRecord).parts
    mesh = ObjectCatalog().get(object_id).load_mesh()
    gs = GraspStrategy.from_dict(strategy)
    motion, grasp = plan_demonstration(gs, (mesh.vertices, mesh.faces), parts, sc.T_world_object, config, seed)
    record = PIOMSequenceRecord(
        object_id=object_id,
        strategy=gs.name,
        seed=seed,
        scene_id=scene.id,
        hand=motion.hand,
        object=motion.object,
        grasp=dict(grasp.metrics),
    )
    with run.draft(
        "PIOMSequence",
        backend="synthetic-clean",
        metrics={f"grasp_{k}": v for k, v in grasp.metrics.items()},
        provenance={"strategy": gs.name},
    ) as draft:
        run.write(draft, record)
        stored = run.put(draft, f"{gs.name}, seed {seed}: {motion.hand.frames} frames", subject=object_id)
    return stored.ref
