"""A MuJoCo model of a table with one free object on it, built with ``MjSpec``.

The world's z axis points up and the table top is the plane ``z = 0``. The object is one
free body: its convex parts collide (group 3, not drawn), its full mesh is drawn (no
collision), and its inertia is given explicitly from the parts so the drawn mesh adds none.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import trimesh

from gen2real.config.schema import SceneConfig
from gen2real.geometry.transforms import mujoco_quat

OBJECT_BODY = "object"
CAMERA = "scene_camera"
COLLISION_GROUP = 3


@dataclass(frozen=True)
class ObjectBody:
    """What the simulator needs of an object: visual mesh, convex parts, mass (kg)."""

    visual: tuple[np.ndarray, np.ndarray]
    parts: tuple[tuple[np.ndarray, np.ndarray], ...]
    mass: float

    def inertial(self) -> tuple[np.ndarray, np.ndarray]:
        """``(com (3,), full inertia [xx, yy, zz, xy, xz, yz])`` at uniform density over the parts."""
        merged = trimesh.util.concatenate([trimesh.Trimesh(v, f, process=False) for v, f in self.parts])
        volume = max(float(merged.volume), 1e-9)
        merged.density = self.mass / volume
        com = np.asarray(merged.center_mass)
        inertia = np.asarray(merged.moment_inertia)  # about the centre of mass, object axes
        # guard against tiny negative eigenvalues from overlapping parts
        w, V = np.linalg.eigh(0.5 * (inertia + inertia.T))
        floor = 1e-7 * max(self.mass, 1e-3)
        inertia = (V * np.maximum(w, floor)) @ V.T
        i = inertia
        return com, np.array([i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]])


def _add_mesh(spec: mujoco.MjSpec, name: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    mesh = spec.add_mesh(name=name)
    mesh.uservert = np.asarray(vertices, dtype=np.float32).ravel().tolist()
    mesh.userface = np.asarray(faces, dtype=np.int32).ravel().tolist()


def table_world_spec(cfg: SceneConfig) -> mujoco.MjSpec:
    """The shared world of every render: clip planes in metres, lights, the table (its top at
    z = 0) and a far floor. The scene and the demonstrator both start from it."""
    spec = mujoco.MjSpec()
    spec.option.timestep = cfg.timestep
    cam = cfg.camera
    spec.visual.global_.offwidth = max(cam.width, 640)
    spec.visual.global_.offheight = max(cam.height, 480)
    # Clip planes are in units of the model extent: pin the extent to 1 m so they are metres.
    spec.stat.extent = 1.0
    spec.stat.center = [0.0, 0.0, 0.0]
    spec.visual.map.znear = cam.znear
    spec.visual.map.zfar = cam.zfar
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]

    world = spec.worldbody
    world.add_light(name="key", pos=[0.3, -0.3, 1.5], dir=[-0.2, 0.2, -1.0], diffuse=[0.6, 0.6, 0.6])
    sx, sy = cfg.table.size
    world.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[sx / 2, sy / 2, 0.01],
        pos=[0.0, 0.0, -0.01],
        rgba=list(cfg.table.rgba),
        friction=list(cfg.table.friction),
    )
    for k, prop in enumerate(cfg.props):  # static background structure, drawn only
        sx, sy, sz = prop.size
        box = prop.shape == "box"
        world.add_geom(
            name=f"prop_{k}",
            type=mujoco.mjtGeom.mjGEOM_BOX if box else mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[sx, sy, sz] if box else [sx, sz, 0.0],
            pos=[prop.xy[0], prop.xy[1], sz],
            quat=[np.cos(np.radians(prop.yaw_deg) / 2), 0.0, 0.0, np.sin(np.radians(prop.yaw_deg) / 2)],
            rgba=list(prop.rgba),
            contype=0,
            conaffinity=0,
        )
    # A floor far below so the depth image has a background even past the table edge.
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[3, 3, 0.1],
        pos=[0, 0, -0.75],
        rgba=[0.35, 0.36, 0.38, 1.0],
        contype=0,
        conaffinity=0,
    )
    return spec


def build_table_scene(
    obj: ObjectBody,
    cfg: SceneConfig,
    T_world_camera_mj: np.ndarray | None = None,
) -> mujoco.MjSpec:
    """The table + object spec; with ``T_world_camera_mj`` (MuJoCo camera axes) a fixed camera.

    Args:
        obj: the object's geometry and mass.
        cfg: scene settings (table size and friction, object look, timestep, camera clip).
        T_world_camera_mj: 4x4 pose of a MuJoCo camera (looks along its -z, y up).
    """
    spec = table_world_spec(cfg)
    spec.modelname = "gen2real_table_scene"
    world = spec.worldbody

    body = world.add_body(name=OBJECT_BODY)
    body.add_freejoint(name="object_free")
    com, inertia = obj.inertial()
    body.explicitinertial = True
    body.mass = obj.mass
    body.ipos = com.tolist()
    body.fullinertia = inertia.tolist()

    _add_mesh(spec, "object_visual", *obj.visual)
    body.add_geom(
        name="object_visual",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname="object_visual",
        rgba=list(cfg.object.rgba),
        contype=0,
        conaffinity=0,
        group=0,
    )
    for i, (v, f) in enumerate(obj.parts):
        _add_mesh(spec, f"object_part_{i}", v, f)
        body.add_geom(
            name=f"object_part_{i}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=f"object_part_{i}",
            group=COLLISION_GROUP,
            rgba=[0.2, 0.6, 0.9, 0.5],
            friction=list(cfg.object.friction),
        )

    if T_world_camera_mj is not None:
        camera = world.add_camera(name=CAMERA)
        camera.pos = T_world_camera_mj[:3, 3].tolist()
        camera.quat = mujoco_quat(T_world_camera_mj[:3, :3]).tolist()
        camera.fovy = cfg.camera.fovy_deg
    return spec
