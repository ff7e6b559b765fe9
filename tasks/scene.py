"""Stage 0b: the object on the table at a seeded pose and the first RGB-D frame (Scene)."""

from __future__ import annotations

import trimesh

from artifacts_schema import ArtifactRef, CollisionAssetRecord
from gen2real.config.schema import SceneConfig
from gen2real.errors import IntegrityError
from gen2real.objects import ObjectCatalog
from gen2real.scene import SCENE_STAGE_VERSION, make_scene
from gen2real.scene.preview import save_rgbd_preview
from gen2real.sim import ObjectBody
from tasks.runtime import Runtime
from tasks.stage import current_run, stage_task


@stage_task("scene", SCENE_STAGE_VERSION)
def scene_task(object_id: str, collision: ArtifactRef, config: SceneConfig, seed: int, runtime: Runtime) -> ArtifactRef:
    """Place ``object_id`` (its collision asset ``collision``) on the table and render the first frame."""
    run = current_run()
    info = ObjectCatalog().get(object_id)
    asset = run.read(collision, CollisionAssetRecord)
    if asset.source_mesh_sha256 != info.mesh_sha256:
        raise IntegrityError(
            f"collision asset {collision.short} was built from another {object_id} mesh "
            f"(sha256 {asset.source_mesh_sha256[:12]}, installed {info.mesh_sha256[:12]}); recompute it"
        )
    mesh = info.load_mesh()
    body = ObjectBody(visual=(mesh.vertices, mesh.faces), parts=asset.parts, mass=asset.mass)
    result = make_scene(body, config, seed, object_id=object_id, object_name=info.name,
                        collision_asset_id=collision.id, source_mesh_sha256=info.mesh_sha256)  # fmt: skip
    with run.draft("Scene", backend=config.backend, metrics=result.metrics) as draft:
        stl = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).export(file_type="stl")
        run.write(draft, result.record, object_stl=stl)
        save_rgbd_preview(result.record.rgb, result.record.depth, draft.path("preview.png"))
        stored = run.put(draft, f"{info.name} at seed {seed}: `preview.png` shows RGB and depth.")
    return stored.ref
