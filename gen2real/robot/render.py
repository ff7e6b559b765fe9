"""Render a robot hand (its own MJCF) posed over the object on the table, from a camera."""

from __future__ import annotations

import warnings

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from gen2real.config.schema import SceneConfig
from gen2real.geometry.transforms import mujoco_quat
from gen2real.sim.render import OPTICAL_TO_MUJOCO, Camera, SceneRenderer
from gen2real.sim.scene_model import CAMERA, table_world_spec

WRIST_JOINTS = ("wrist_x", "wrist_y", "wrist_z", "wrist_rx", "wrist_ry", "wrist_rz")


def wrist_qpos(T_world_wrist: np.ndarray) -> np.ndarray:
    """The floating wrist's (x, y, z, rx, ry, rz) for a pose: three slides, then hinges about
    x, y, z applied in that order along the chain (intrinsic XYZ Euler angles)."""
    rx, ry, rz = Rotation.from_matrix(T_world_wrist[:3, :3]).as_euler("XYZ")
    return np.array([*T_world_wrist[:3, 3], rx, ry, rz])


def render_robot_over_object(
    robot_mjcf,
    visual: tuple[np.ndarray, np.ndarray],
    cfg: SceneConfig,
    T_world_camera: np.ndarray,
    poses: list[tuple[np.ndarray, np.ndarray, dict[str, float]]],
) -> np.ndarray:
    """``(N, H, W, 3)`` uint8 renders, one per ``(T_world_object, T_world_wrist, joints)``.

    The hand needs the floating wrist joints of :data:`WRIST_JOINTS` (the project's MJCF has
    them); joints are set kinematically (no physics step)."""
    spec = table_world_spec(cfg)
    world = spec.worldbody
    obj = world.add_body(name="object", mocap=True)
    m = spec.add_mesh(name="object_visual")
    m.uservert = np.asarray(visual[0], dtype=np.float32).ravel().tolist()
    m.userface = np.asarray(visual[1], dtype=np.int32).ravel().tolist()
    obj.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="object_visual", rgba=list(cfg.object.rgba),
                 contype=0, conaffinity=0)  # fmt: skip
    hand = mujoco.MjSpec.from_file(str(robot_mjcf))
    # the world's step rules win on attach; matching them keeps MuJoCo from printing a conflict
    hand.option.timestep, hand.option.integrator = spec.option.timestep, spec.option.integrator
    spec.attach(hand, prefix="robot_", frame=world.add_frame())
    camera = world.add_camera(name=CAMERA)
    camera.fovy = cfg.camera.fovy_deg
    with warnings.catch_warnings():  # the hand's own <option> loses to the world's: expected
        warnings.filterwarnings("ignore", message="Attach conflict")
        model = spec.compile()
    data = mujoco.MjData(model)
    cam_id, mocap = model.camera(CAMERA).id, model.body("object").mocapid[0]
    model.cam_pos[cam_id] = T_world_camera[:3, 3]
    model.cam_quat[cam_id] = mujoco_quat(T_world_camera[:3, :3] @ OPTICAL_TO_MUJOCO)
    cam = cfg.camera
    out = np.zeros((len(poses), cam.height, cam.width, 3), dtype=np.uint8)
    with SceneRenderer(model, Camera(CAMERA, cam.width, cam.height, cam.zfar), cfg.render) as r:
        for i, (T_obj, T_wrist, joints) in enumerate(poses):
            data.mocap_pos[mocap] = T_obj[:3, 3]
            data.mocap_quat[mocap] = mujoco_quat(T_obj[:3, :3])
            for name, v in zip(WRIST_JOINTS, wrist_qpos(T_wrist), strict=True):
                data.qpos[model.joint(f"robot_{name}").qposadr[0]] = v
            for name, v in joints.items():
                data.qpos[model.joint(f"robot_{name}").qposadr[0]] = v
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            out[i] = r.rgb(data)
    return out
