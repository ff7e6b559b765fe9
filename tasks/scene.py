"""Stage 0 tasks: the object's collision asset (convex decomposition) and the Scene."""

from __future__ import annotations

import time

import trimesh
from prefect import task

from artifacts_schema import ArtifactRef, CollisionAssetRecord, current_version
from gen2real import __version__
from gen2real.config.schema import CollisionConfig, SceneConfig
from gen2real.errors import IntegrityError
from gen2real.objects import ObjectCatalog
from gen2real.objects.collision import COLLISION_STAGE_VERSION, build_collision_asset
from gen2real.scene import SCENE_STAGE_VERSION, make_scene
from gen2real.scene.preview import save_rgbd_preview
from gen2real.sim import ObjectBody
from gen2real.store import ArtifactDraft
from tasks.caching import StageCachePolicy, stage_cache_key
from tasks.runtime import Runtime
from tasks.ui import Progress, artifact_key, publish


@task(
    name="collision",
    cache_policy=StageCachePolicy(stage="collision", version=COLLISION_STAGE_VERSION),
    persist_result=True,
)
def collision_task(object_id: str, config: CollisionConfig, runtime: Runtime) -> ArtifactRef:
    """Convex decomposition of ``object_id``'s YCB mesh, stored as a CollisionAsset."""
    t0 = time.perf_counter()
    info = ObjectCatalog().get(object_id)
    progress = Progress(artifact_key("collision", object_id, "progress"), f"convex decomposition of {object_id}")
    record, metrics = build_collision_asset(info, config)
    progress.update(90.0)
    with ArtifactDraft(
        type="CollisionAsset",
        schema_version=current_version("CollisionAsset"),
        stage="collision",
        stage_version=COLLISION_STAGE_VERSION,
        backend=config.method,
        config=config.model_dump(mode="json"),
        seed=config.seed,
        cache_key=stage_cache_key("collision", COLLISION_STAGE_VERSION, {"object_id": object_id, "config": config}),
        metrics=metrics,
        provenance={"gen2real": __version__, "object_id": object_id},
    ) as draft:
        record.write_mcap(draft.path("collision.mcap"), draft.provenance_fields(), draft.config)
        draft.timings["total"] = time.perf_counter() - t0
        stored = runtime.store().put(draft)
    progress.update(100.0)
    publish("collision", object_id, stored, f"{metrics['parts']} convex parts ({config.method}).")
    return stored.ref


@task(
    name="scene",
    cache_policy=StageCachePolicy(stage="scene", version=SCENE_STAGE_VERSION),
    persist_result=True,
)
def scene_task(object_id: str, collision: ArtifactRef, config: SceneConfig, seed: int, runtime: Runtime) -> ArtifactRef:
    """The object on the table at a seeded pose and the first RGB-D frame, stored as a Scene."""
    t0 = time.perf_counter()
    store = runtime.store()
    info = ObjectCatalog().get(object_id)
    col = store.get(collision.id)
    asset = CollisionAssetRecord.read_mcap(col.path("collision.mcap"))
    if asset.source_mesh_sha256 != info.mesh_sha256:
        raise IntegrityError(
            f"collision asset {collision.short} was built from another {object_id} mesh "
            f"(sha256 {asset.source_mesh_sha256[:12]}, installed {info.mesh_sha256[:12]}); recompute it"
        )
    mesh = info.load_mesh()
    body = ObjectBody(visual=(mesh.vertices, mesh.faces), parts=asset.parts, mass=asset.mass)
    result = make_scene(
        body,
        config,
        seed,
        object_id=object_id,
        object_name=info.name,
        collision_asset_id=collision.id,
        source_mesh_sha256=info.mesh_sha256,
    )
    t_compute = time.perf_counter() - t0
    with ArtifactDraft(
        type="Scene",
        schema_version=current_version("Scene"),
        stage="scene",
        stage_version=SCENE_STAGE_VERSION,
        backend=config.backend,
        config=config.model_dump(mode="json"),
        parents={"collision": collision.id},
        seed=seed,
        cache_key=stage_cache_key(
            "scene",
            SCENE_STAGE_VERSION,
            {"object_id": object_id, "collision": collision, "config": config, "seed": seed},
        ),
        metrics=result.metrics,
        provenance={"gen2real": __version__, "object_id": object_id},
    ) as draft:
        stl = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).export(file_type="stl")
        result.record.write_mcap(draft.path("scene.mcap"), draft.provenance_fields(), draft.config, object_stl=stl)
        save_rgbd_preview(result.record.rgb, result.record.depth, draft.path("preview.png"))
        draft.timings.update(compute=t_compute, total=time.perf_counter() - t0)
        stored = store.put(draft)
    publish(
        "scene",
        object_id,
        stored,
        f"{info.name} at seed {seed}: `preview.png` shows RGB and depth.",
    )
    return stored.ref
