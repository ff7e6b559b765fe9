"""Render a demonstration with MuJoCo: the table, the object (kinematic) and a skin-coloured
capsule hand, from the Scene's camera (optionally drifting)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from gen2real.config.schema import SceneConfig
from gen2real.geometry.transforms import mujoco_quat
from gen2real.hand import HandModel
from gen2real.sim.render import OPTICAL_TO_MUJOCO, Camera, SceneRenderer
from gen2real.sim.scene_model import CAMERA, table_world_spec

SKIN_RGBA = (0.87, 0.66, 0.55, 1.0)
HIDDEN_GROUP = 5


@dataclass(frozen=True)
class RenderedClip:
    rgb: np.ndarray  # (T, H, W, 3) uint8
    depth: np.ndarray  # (T, H, W) float32 metres, 0 = nothing


def _quat_z_to(d: np.ndarray) -> np.ndarray:
    """MuJoCo quaternion rotating +z onto unit vector ``d``."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, d)
    c = float(z @ d)
    if np.linalg.norm(v) < 1e-9:
        return np.array([1.0, 0.0, 0.0, 0.0]) if c > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    q = np.array([1.0 + c, *v])
    return q / np.linalg.norm(q)


def hand_segments(model: HandModel, global_orient, transl, pose) -> tuple[np.ndarray, np.ndarray]:
    """Capsule endpoints ``(A, B)`` (T, C, 3) of the posed hand over a clip."""
    with torch.no_grad():
        to = lambda x: torch.as_tensor(np.asarray(x), dtype=model.dtype)  # noqa: E731
        out = model(to(global_orient), to(pose), to(transl), with_points=False)
        A, B = model.capsule_segments(out)
    return A.numpy().astype(np.float64), B.numpy().astype(np.float64)


def render_clip(
    visual: tuple[np.ndarray, np.ndarray],
    cfg: SceneConfig,
    T_world_camera: np.ndarray,
    T_world_object: np.ndarray,
    segments: tuple[np.ndarray, np.ndarray],
    radii: np.ndarray,
    object_scale: np.ndarray | None = None,
    camera_poses: np.ndarray | None = None,
    scale_levels: int = 6,
) -> RenderedClip:
    """Render T frames.

    Args:
        visual: the object's mesh (vertices, faces), object frame.
        T_world_camera: (4, 4) the Scene's camera (optical frame); ``camera_poses`` (T, 4, 4)
            overrides it per frame (camera drift).
        T_world_object: (T, 4, 4) object pose per frame.
        segments: hand capsule endpoints ``(A, B)`` (T, C, 3); ``radii`` (C,).
        object_scale: (T,) apparent object scale per frame (scale drift), quantized to
            ``scale_levels`` pre-built copies of the mesh.
    """
    A, B = segments
    T = len(T_world_object)
    lengths = np.linalg.norm(B[0] - A[0], axis=-1)
    spec = table_world_spec(cfg)
    cam = cfg.camera
    world = spec.worldbody
    scales = np.ones(1) if object_scale is None else np.linspace(object_scale.min(), object_scale.max(), scale_levels)
    obj = world.add_body(name="object", mocap=True)
    for k, sc in enumerate(scales):
        m = spec.add_mesh(name=f"object_{k}")
        m.uservert = (np.asarray(visual[0]) * sc).astype(np.float32).ravel().tolist()
        m.userface = np.asarray(visual[1], dtype=np.int32).ravel().tolist()
        obj.add_geom(
            name=f"object_{k}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=f"object_{k}",
            rgba=list(cfg.object.rgba),
            contype=0,
            conaffinity=0,
            group=0 if k == 0 else HIDDEN_GROUP,
        )
    for c in range(A.shape[1]):
        b = world.add_body(name=f"hand_{c}", mocap=True)
        b.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[float(radii[c]), max(float(lengths[c]) / 2, 1e-4), 0],
            rgba=list(SKIN_RGBA),
            contype=0,
            conaffinity=0,
        )
    camera = world.add_camera(name=CAMERA)
    camera.fovy = cam.fovy_deg
    model = spec.compile()
    data = mujoco.MjData(model)
    obj_geoms = [model.geom(f"object_{k}").id for k in range(len(scales))]
    obj_mocap = model.body("object").mocapid[0]
    hand_mocap = [model.body(f"hand_{c}").mocapid[0] for c in range(A.shape[1])]
    cam_id = model.camera(CAMERA).id
    rgb = np.zeros((T, cam.height, cam.width, 3), dtype=np.uint8)
    depth = np.zeros((T, cam.height, cam.width), dtype=np.float32)
    with SceneRenderer(model, Camera(CAMERA, cam.width, cam.height, cam.zfar), cfg.render) as r:
        for i in range(T):
            Tc = T_world_camera if camera_poses is None else camera_poses[i]
            model.cam_pos[cam_id] = Tc[:3, 3]
            model.cam_quat[cam_id] = mujoco_quat(Tc[:3, :3] @ OPTICAL_TO_MUJOCO)
            level = 0 if object_scale is None else int(np.argmin(np.abs(scales - object_scale[i])))
            for k, g in enumerate(obj_geoms):
                model.geom_group[g] = 0 if k == level else HIDDEN_GROUP
            data.mocap_pos[obj_mocap] = T_world_object[i][:3, 3]
            data.mocap_quat[obj_mocap] = mujoco_quat(T_world_object[i][:3, :3])
            for c, mid in enumerate(hand_mocap):
                d = B[i, c] - A[i, c]
                n = np.linalg.norm(d)
                data.mocap_pos[mid] = 0.5 * (A[i, c] + B[i, c])
                data.mocap_quat[mid] = _quat_z_to(d / n if n > 1e-9 else np.array([0.0, 0.0, 1.0]))
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            rgb[i] = r.rgb(data)
            depth[i] = r.depth(data)
    return RenderedClip(rgb=rgb, depth=depth)
