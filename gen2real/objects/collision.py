"""Collision geometry by approximate convex decomposition (CoACD, Wei et al., SIGGRAPH 2022).

MuJoCo collides a mesh through its convex hull, so a mug's handle or a banana's curve needs
several convex parts. The mesh is first decimated with open3d's quadric decimation (CoACD on
the full 16k-face YCB mesh takes minutes; on ~1.5k faces, seconds).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from gen2real.config.schema import CollisionConfig


@dataclass(frozen=True)
class Decomposition:
    parts: tuple[tuple[np.ndarray, np.ndarray], ...]
    """``(vertices (V, 3) float64, faces (F, 3) int64)`` per convex part, object frame, metres."""
    input_faces: int
    decimated_faces: int

    @property
    def volume(self) -> float:
        return float(sum(trimesh.Trimesh(v, f).volume for v, f in self.parts))


def decimate(mesh: trimesh.Trimesh, target_faces: int) -> trimesh.Trimesh:
    """Quadric-error decimation to about ``target_faces`` faces (open3d)."""
    if len(mesh.faces) <= target_faces:
        return mesh
    from gen2real.open3d_serial import o3d

    o3 = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.asarray(mesh.vertices, dtype=np.float64)),
        o3d.utility.Vector3iVector(np.asarray(mesh.faces, dtype=np.int32)),
    )
    o3 = o3.simplify_quadric_decimation(target_number_of_triangles=int(target_faces))
    o3.remove_degenerate_triangles()
    o3.remove_unreferenced_vertices()
    return trimesh.Trimesh(np.asarray(o3.vertices), np.asarray(o3.triangles), process=True)


def _hull(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    hull = trimesh.convex.convex_hull(vertices)
    return np.asarray(hull.vertices, dtype=np.float64), np.asarray(hull.faces, dtype=np.int64)


def decompose(mesh: trimesh.Trimesh, cfg: CollisionConfig) -> Decomposition:
    """Convex parts of ``mesh`` per ``cfg`` (``coacd`` or a single ``convex_hull``).

    Each CoACD part is re-hulled with qhull so every part is exactly convex and
    outward-oriented, as MuJoCo expects.
    """
    small = decimate(mesh, cfg.target_faces)
    if cfg.method == "convex_hull":
        parts = (_hull(np.asarray(mesh.vertices)),)
    else:
        import coacd

        coacd.set_log_level("error")
        cm = coacd.Mesh(np.asarray(small.vertices, dtype=np.float64), np.asarray(small.faces, dtype=np.int64))
        raw = coacd.run_coacd(
            cm,
            threshold=cfg.threshold,
            max_convex_hull=cfg.max_convex_hull,
            preprocess_mode=cfg.preprocess_mode,
            resolution=cfg.resolution,
            mcts_iterations=cfg.mcts_iterations,
            seed=cfg.seed,
        )
        parts = tuple(_hull(np.asarray(v)) for v, _ in raw if len(v) >= 4)
        if not parts:
            parts = (_hull(np.asarray(mesh.vertices)),)
    return Decomposition(parts=parts, input_faces=len(mesh.faces), decimated_faces=len(small.faces))


COLLISION_STAGE_VERSION = "1"


def build_collision_asset(info, cfg: CollisionConfig):
    """The :class:`~artifacts_schema.CollisionAssetRecord` of a catalogued object, and metrics.

    Mass: the catalogued (measured) mass when known, else ``density`` x the parts' volume is
    left to the caller; here unknown masses use 500 kg/m^3 over the convex parts.
    """
    import time

    from artifacts_schema import CollisionAssetRecord

    mesh = info.load_mesh()
    t0 = time.perf_counter()
    dec = decompose(mesh, cfg)
    seconds = time.perf_counter() - t0
    hull_volume = float(mesh.convex_hull.volume)
    mass = info.mass if info.mass is not None else 500.0 * dec.volume
    record = CollisionAssetRecord(
        object_id=info.object_id,
        source=info.source,
        source_mesh_sha256=info.mesh_sha256,
        method=cfg.method,
        mass=float(mass),
        parts=dec.parts,
    )
    metrics = {
        "parts": len(dec.parts),
        "input_faces": dec.input_faces,
        "decimated_faces": dec.decimated_faces,
        "parts_volume_m3": dec.volume,
        "hull_volume_m3": hull_volume,
        "parts_to_hull_volume": dec.volume / hull_volume if hull_volume > 0 else float("nan"),
        "mass_kg": float(mass),
        "mass_source": "catalogue" if info.mass is not None else "density",
        "decompose_seconds": seconds,
    }
    return record, metrics
