"""Scene (stage 0) and CollisionAsset records, and their MCAP layout.

Scene MCAP (``scene.mcap``), all at log time 0:

==========================  ===========================  ====================================
topic                       schema                       content
==========================  ===========================  ====================================
``/scene/info``             gen2real.SceneInfo (JSON)    ids, exact float64 poses, intrinsics
``/camera/calibration``     foxglove.CameraCalibration   K of the ``camera`` optical frame
``/camera/rgb``             foxglove.RawImage rgb8       first RGB frame, (H, W, 3) uint8
``/camera/depth``           foxglove.RawImage 32FC1      first depth frame, metres, 0 = none
``/tf``                     foxglove.FrameTransforms     world→object, world→camera
``/scene/entities``         foxglove.SceneUpdate         table box and object mesh (STL)
==========================  ===========================  ====================================

CollisionAsset MCAP (``collision.mcap``): ``/collision/parts`` (gen2real.MeshParts, exact
float64 vertices in the object frame) and ``/collision/entities`` (SceneUpdate, one STL per
part) for viewing. Both carry ``provenance`` metadata and a ``config.json`` attachment.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from artifacts_schema import foxglove as fx
from artifacts_schema.errors import SchemaError
from artifacts_schema.mcap_io import McapReader, McapWriter
from artifacts_schema.registry import check_version

SCENE_SCHEMA_VERSION = 1
COLLISION_SCHEMA_VERSION = 1
WORLD, OBJECT, CAMERA = "world", "object", "camera"


def _mat4(value: Any, name: str) -> np.ndarray:
    T = np.asarray(value, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise SchemaError(f"{name} must be a finite 4x4 transform, got shape {T.shape}")
    if not np.allclose(T[3], [0, 0, 0, 1]) or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6):
        raise SchemaError(f"{name} is not a rigid transform")
    return T


def _stl_bytes(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    import trimesh

    buf = io.BytesIO()
    trimesh.Trimesh(vertices=vertices, faces=faces, process=False).export(buf, file_type="stl")
    return buf.getvalue()


def _write_provenance(w: McapWriter, provenance: dict[str, Any], config: dict[str, Any]) -> None:
    w.add_metadata("provenance", provenance)
    w.add_attachment("config.json", json.dumps(config, sort_keys=True, indent=1).encode())


def _read_version(r: McapReader, artifact_type: str) -> None:
    meta = r.metadata().get("provenance")
    if meta is None:
        raise SchemaError(f"{r.path}: no provenance metadata; not a gen2real {artifact_type} file")
    if meta.get("artifact_type") != artifact_type:
        raise SchemaError(f"{r.path} holds a {meta.get('artifact_type')}, not a {artifact_type}")
    check_version(artifact_type, int(meta.get("schema_version", "-1")))


@dataclass(frozen=True)
class CameraModel:
    """Pinhole intrinsics (pixels) of an undistorted camera; depth along the optical axis."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    znear: float
    zfar: float

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in ("width", "height", "fx", "fy", "cx", "cy", "znear", "zfar")}


@dataclass(frozen=True)
class CollisionAssetRecord:
    """Convex parts of one object mesh, in the object frame (metres)."""

    object_id: str
    source: str
    source_mesh_sha256: str
    method: str
    mass: float
    parts: tuple[tuple[np.ndarray, np.ndarray], ...]
    """``(vertices (V, 3) float64, faces (F, 3) int64)`` per convex part."""

    def write_mcap(self, path: Path, provenance: dict[str, Any], config: dict[str, Any]) -> None:
        prov = {
            **provenance,
            "artifact_type": "CollisionAsset",
            "schema_version": COLLISION_SCHEMA_VERSION,
        }
        with McapWriter(path) as w:
            _write_provenance(w, prov, config)
            w.add_json(
                "/collision/parts",
                "gen2real.MeshParts",
                {
                    "schema_version": COLLISION_SCHEMA_VERSION,
                    "object_id": self.object_id,
                    "source": self.source,
                    "source_mesh_sha256": self.source_mesh_sha256,
                    "method": self.method,
                    "mass": self.mass,
                    "parts": [{"vertices": v, "faces": f} for v, f in self.parts],
                },
                0,
            )
            meshes = [(_stl_bytes(v, f), np.eye(4), (0.2, 0.6, 0.9, 0.6)) for v, f in self.parts]
            w.add_protobuf("/collision/entities", fx.scene_update("collision", OBJECT, 0, meshes=meshes), 0)

    @classmethod
    def read_mcap(cls, path: Path) -> CollisionAssetRecord:
        with McapReader(path) as r:
            _read_version(r, "CollisionAsset")
            msg = r.one("/collision/parts").value
        parts = tuple(
            (np.asarray(p["vertices"], dtype=np.float64), np.asarray(p["faces"], dtype=np.int64)) for p in msg["parts"]
        )
        return cls(
            object_id=msg["object_id"],
            source=msg["source"],
            source_mesh_sha256=msg["source_mesh_sha256"],
            method=msg["method"],
            mass=float(msg["mass"]),
            parts=parts,
        )


@dataclass(frozen=True)
class SceneRecord:
    """Stage 0 output: the object resting on the table, the camera, the first RGB-D frame.

    ``T_world_object`` and ``T_world_camera`` are 4x4 float64 (metres); the camera frame is
    OpenCV's optical frame. ``rgb`` is (H, W, 3) uint8; ``depth`` (H, W) float32 metres along
    the optical axis, 0 where nothing is within ``[znear, zfar]``.
    """

    object_id: str
    object_name: str
    collision_asset_id: str
    source_mesh_sha256: str
    object_mass: float
    T_world_object: np.ndarray
    T_world_camera: np.ndarray
    camera: CameraModel
    table_height: float
    table_size: tuple[float, float]
    rgb: np.ndarray
    depth: np.ndarray
    extras: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _mat4(self.T_world_object, "T_world_object")
        _mat4(self.T_world_camera, "T_world_camera")
        h, w = self.camera.height, self.camera.width
        if self.rgb.shape != (h, w, 3) or self.rgb.dtype != np.uint8:
            raise SchemaError(f"rgb must be ({h}, {w}, 3) uint8, got {self.rgb.shape} {self.rgb.dtype}")
        if self.depth.shape != (h, w) or self.depth.dtype != np.float32:
            raise SchemaError(f"depth must be ({h}, {w}) float32, got {self.depth.shape} {self.depth.dtype}")

    def write_mcap(
        self,
        path: Path,
        provenance: dict[str, Any],
        config: dict[str, Any],
        object_stl: bytes | None = None,
    ) -> None:
        prov = {**provenance, "artifact_type": "Scene", "schema_version": SCENE_SCHEMA_VERSION}
        with McapWriter(path) as w:
            _write_provenance(w, prov, config)
            w.add_json(
                "/scene/info",
                "gen2real.SceneInfo",
                {
                    "schema_version": SCENE_SCHEMA_VERSION,
                    "object_id": self.object_id,
                    "object_name": self.object_name,
                    "collision_asset_id": self.collision_asset_id,
                    "source_mesh_sha256": self.source_mesh_sha256,
                    "object_mass": self.object_mass,
                    "T_world_object": self.T_world_object,
                    "T_world_camera": self.T_world_camera,
                    "camera": self.camera.as_dict(),
                    "table_height": self.table_height,
                    "table_size": list(self.table_size),
                    "depth_units": "m",
                },
                0,
            )
            cam = self.camera
            w.add_protobuf(
                "/camera/calibration",
                fx.camera_calibration(cam.K, cam.width, cam.height, CAMERA, 0),
                0,
            )
            w.add_protobuf("/camera/rgb", fx.raw_image(self.rgb, CAMERA, 0, "rgb8"), 0)
            w.add_protobuf("/camera/depth", fx.raw_image(self.depth, CAMERA, 0, "32FC1"), 0)
            w.add_protobuf(
                "/tf",
                fx.frame_transforms([(WORLD, OBJECT, self.T_world_object), (WORLD, CAMERA, self.T_world_camera)], 0),
                0,
            )
            table_T = np.eye(4)
            table_T[2, 3] = self.table_height - 0.01
            cubes = [(table_T, (*self.table_size, 0.02), (0.55, 0.42, 0.3, 1.0))]
            meshes = [(object_stl, self.T_world_object, (0.85, 0.85, 0.82, 1.0))] if object_stl else []
            w.add_protobuf("/scene/entities", fx.scene_update("scene", WORLD, 0, meshes=meshes, cubes=cubes), 0)

    @classmethod
    def read_mcap(cls, path: Path) -> SceneRecord:
        with McapReader(path) as r:
            _read_version(r, "Scene")
            info = r.one("/scene/info").value
            rgb = fx.decode_raw_image(r.one("/camera/rgb").value)
            depth = fx.decode_raw_image(r.one("/camera/depth").value)
        return cls(
            object_id=info["object_id"],
            object_name=info["object_name"],
            collision_asset_id=info["collision_asset_id"],
            source_mesh_sha256=info["source_mesh_sha256"],
            object_mass=float(info["object_mass"]),
            T_world_object=_mat4(info["T_world_object"], "T_world_object"),
            T_world_camera=_mat4(info["T_world_camera"], "T_world_camera"),
            camera=CameraModel(**info["camera"]),
            table_height=float(info["table_height"]),
            table_size=tuple(info["table_size"]),
            rgb=rgb,
            depth=depth,
        )
