"""Clean renders of a known hand and object, for the perception round-trip tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from gen2real.config.schema import SceneConfig
from gen2real.demo.render import hand_segments, render_clip
from gen2real.hand import HandModel, JointLimits
from gen2real.objects import ObjectCatalog
from gen2real.scene.stage import camera_pose
from gen2real.trajectory import keypoints_from

OBJECT = "025_mug"  # the handle breaks the symmetry: the rotation is checkable


@dataclass
class Clip:
    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    T_world_camera: np.ndarray  # (T, 4, 4) as rendered
    T_world_object: np.ndarray  # (T, 4, 4)
    keypoints: np.ndarray  # (T, 21, 3) world
    mesh: tuple[np.ndarray, np.ndarray]
    fps: float = 8.0


def _wrist_R() -> np.ndarray:
    # the back of the hand toward the camera, fingers across the view (toward -y): every finger in sight
    x = np.array([0.0, -1.0, 0.0])
    z = np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)
    return np.stack([x, np.cross(z, x), z], axis=1)


def render(n: int = 4, *, hand_away: tuple[int, ...] = (), object_away: tuple[int, ...] = (), lift: float = 0.0,
           drift_m: float = 0.0, drift_deg: float = 0.0, hand: bool = True) -> Clip:  # fmt: skip
    """``n`` frames: the mug resting (then rising ``lift`` m), an open hand moving beside it.
    Frames in ``hand_away`` / ``object_away`` put the hand / object out of view."""
    cfg = SceneConfig()
    mesh = ObjectCatalog().get(OBJECT).load_mesh()
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    T_obj = np.repeat(np.eye(4)[None], n, 0)
    R = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    for i in range(n):
        T_obj[i, :3, :3] = R
        T_obj[i, :3, 3] = [0.0, -0.02, -(v @ R.T)[:, 2].min() + lift * i / max(n - 1, 1)]
        if i in object_away:
            T_obj[i, :3, 3] = [0.0, 0.0, -3.0]  # under the table and the floor
    model = HandModel(n_points=400, dtype=torch.float64)
    pose = JointLimits(dtype=torch.float64).flexion_pose(0.25).numpy()
    orient = np.repeat(Rotation.from_matrix(_wrist_R()).as_rotvec()[None], n, 0)
    transl = np.stack([[0.02 - 0.01 * i, 0.14, 0.12] for i in range(n)])
    for i in range(n):
        if i in hand_away or not hand:
            transl[i] = [0.0, 0.0, -3.0]
    poses = np.repeat(pose[None], n, 0)
    segs = hand_segments(model, orient, transl, poses)
    T_cam = camera_pose(cfg)
    cams = np.repeat(T_cam[None], n, 0)
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    for i in range(n):
        s = i / max(n - 1, 1)
        cams[i, :3, :3] = Rotation.from_rotvec(axis * np.radians(drift_deg) * s).as_matrix() @ T_cam[:3, :3]
        cams[i, :3, 3] = T_cam[:3, 3] + np.array([0.6, 0.6, -0.5]) / np.linalg.norm([0.6, 0.6, -0.5]) * drift_m * s
    clip = render_clip((v, f), cfg, T_cam, T_obj, segs, model.capsule_radii.numpy(), camera_poses=cams)
    kp = keypoints_from(orient, transl, poses)
    from gen2real.geometry.camera import intrinsics_from_fovy

    fx, fy, cx, cy = intrinsics_from_fovy(cfg.camera.width, cfg.camera.height, cfg.camera.fovy_deg)
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    return Clip(clip.rgb, clip.depth, K, cams, T_obj, kp, (v, f))


@pytest.fixture(scope="session")
def clean_clip() -> Clip:
    return render(4)


def demonstration(object_id: str = OBJECT, duration: float = 2.0, fps: float = 8.0, seed: int = 0) -> Clip:
    """The synthetic demonstrator's clip (hand approaching and grasping), every defect off, with
    the rendered depth: what the perception stages see on a perfect generated video."""
    import trimesh

    from gen2real.config.schema import DefectsConfig, GraspConfig, VideoConfig
    from gen2real.demo.language import StrategyBook
    from gen2real.demo.synthetic import make_demonstration
    from gen2real.geometry.camera import intrinsics_from_fovy
    from gen2real.scene.stage import sample_placement

    cfg = SceneConfig()
    info = ObjectCatalog().get(object_id)
    mesh = info.load_mesh()
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    hull = trimesh.Trimesh(v, f, process=False).convex_hull
    parts = ((np.asarray(hull.vertices), np.asarray(hull.faces)),)
    T_obj = sample_placement(parts, cfg, seed)
    T_obj[2, 3] -= cfg.placement.drop_height
    vcfg = VideoConfig(fps=fps, duration=duration, phases=(0.5, 0.75, 0.95), hand_points=400,
                       grasp=GraspConfig(restarts=4, iterations=100), defects=DefectsConfig(
                           hand_jitter_m=0, hand_jitter_rad=0, penetration_m=0, object_position_drift_m=0,
                           object_scale_drift=0, camera_drift_m=0, camera_drift_deg=0, flicker=0))  # fmt: skip
    strategy = StrategyBook().choose(object_id, None, info.name)
    d = make_demonstration(strategy, (v, f), parts, T_obj, camera_pose(cfg), cfg, vcfg, seed)
    fx, fy, cx, cy = intrinsics_from_fovy(cfg.camera.width, cfg.camera.height, cfg.camera.fovy_deg)
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    return Clip(d.rgb, d.depth, K, d.camera_poses, d.rendered.object.T_object, d.rendered.hand.keypoints, (v, f), fps)


@pytest.fixture(scope="session")
def demo_clip() -> Clip:
    return demonstration()


def to_camera(T_world_camera: np.ndarray, T_world_x: np.ndarray) -> np.ndarray:
    return np.linalg.inv(T_world_camera) @ T_world_x
