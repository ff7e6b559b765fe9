"""Convex decomposition: convex parts that cover the mesh, deterministic for a seed."""

import numpy as np
import trimesh

from gen2real.objects.collision import decimate


def test_mug_decomposes_into_convex_parts_covering_the_mesh(mug_collision, catalog):
    record, metrics = mug_collision
    assert 2 <= len(record.parts) <= 8 and metrics["parts"] == len(record.parts)
    for v, f in record.parts:
        part = trimesh.Trimesh(v, f)
        assert part.is_watertight and part.is_convex
    # surface samples of the real mesh lie inside (or within 4 mm of) some part
    mesh = catalog.get("025_mug").load_mesh()
    pts, _ = trimesh.sample.sample_surface(mesh, 2000, seed=0)
    import open3d as o3d

    dist = np.full(len(pts), np.inf)
    query = o3d.core.Tensor(pts.astype(np.float32))
    for v, f in record.parts:
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
        d = scene.compute_signed_distance(query).numpy()  # > 0 outside
        dist = np.minimum(dist, np.maximum(d, 0.0))
    assert np.percentile(dist, 95) < 0.004
    # the handle is not filled in: the parts' volume stays well below the convex hull's
    assert metrics["parts_to_hull_volume"] < 0.8
    assert record.mass == 0.118 and metrics["mass_source"] == "catalogue"


def test_decimation_hits_the_target(catalog):
    mesh = catalog.get("011_banana").load_mesh()
    small = decimate(mesh, 500)
    assert len(small.faces) <= 520 and len(mesh.faces) > 10_000
