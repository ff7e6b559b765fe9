"""The ``synthetic`` video backend: a human-hand demonstrator rendered in MuJoCo, then the
defects of generated video added on purpose, each a config knob with the run's seed.

Returns the video (what a generator would give: RGB frames, fps, the nominal camera) and
the GroundTruth (the clean hand and object trajectories, the trajectories as rendered,
the true camera poses and the rendered depth). GroundTruth is for evaluation and training
only; no stage of the per-object flow may read it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch
import trimesh
from scipy.spatial.transform import Rotation

from gen2real.config.schema import DefectsConfig, SceneConfig, VideoConfig
from gen2real.demo.grasp import Grasp, synthesize_grasp
from gen2real.demo.language import GraspStrategy
from gen2real.demo.render import hand_segments, render_clip
from gen2real.demo.trajectory import DemoMotion, demo_motion
from gen2real.hand import HandModel, JointLimits
from gen2real.trajectory import HandTrajectory


@dataclass(frozen=True)
class Demonstration:
    """A rendered demonstration: the video a generator would give and the truth behind it
    (``clean``: the planned motion, ``rendered``: the motion the frames show; world frame)."""

    rgb: np.ndarray  # (T, H, W, 3) uint8, with defects
    depth: np.ndarray  # (T, H, W) float32 metres of the rendered frames (before flicker)
    fps: float
    clean: DemoMotion
    rendered: DemoMotion  # what the frames show (jittered hand, drifting object)
    camera_poses: np.ndarray  # (T, 4, 4) true T_world_camera per frame (drift included)
    object_scale: np.ndarray  # (T,) apparent object scale per frame
    grasp: Grasp
    metrics: dict


def apply_defects(
    motion: DemoMotion,
    T_world_camera: np.ndarray,
    approach_world: np.ndarray,
    d: DefectsConfig,
    rng: np.random.Generator,
) -> tuple[DemoMotion, np.ndarray, np.ndarray]:
    """The motion as a flawed generator would render it (hand jitter and penetration, object
    drift: its keypoints recomputed from the jittered motion), the per-frame camera (T, 4, 4)
    and the object's apparent scale (T,)."""
    hand = motion.hand
    n = hand.frames
    s = hand.times / hand.times[-1]
    transl = hand.transl + rng.normal(0.0, d.hand_jitter_m, (n, 3))
    pose = hand.pose + rng.normal(0.0, d.hand_jitter_rad, (n, 45))
    holding = motion.phase >= 2
    transl = transl + holding[:, None] * approach_world[None] * d.penetration_m
    drift_dir = np.array([*rng.normal(size=2), 0.0])
    drift_dir /= max(np.linalg.norm(drift_dir), 1e-9)
    T_obj = motion.object.T_object.copy()
    T_obj[:, :3, 3] += s[:, None] * d.object_position_drift_m * drift_dir[None]
    scale = 1.0 + s * d.object_scale_drift
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    cam_dir = rng.normal(size=3)
    cam_dir /= np.linalg.norm(cam_dir)
    cams = np.repeat(T_world_camera[None], n, axis=0)
    for i in range(n):
        R = Rotation.from_rotvec(axis * np.deg2rad(d.camera_drift_deg) * s[i]).as_matrix()
        cams[i, :3, :3] = R @ T_world_camera[:3, :3]
        cams[i, :3, 3] = T_world_camera[:3, 3] + cam_dir * d.camera_drift_m * s[i]
    rendered = DemoMotion(
        HandTrajectory.from_motion(hand.global_orient, transl, pose, fps=hand.fps, frame="world"),
        replace(motion.object, T_object=T_obj),
        motion.grasped,
        motion.phase,
    )
    return rendered, cams, scale


#: the share of the hand the other sense must show beyond the first to be taken instead
VISIBILITY_MARGIN = 0.05


def hand_visibility(motion: DemoMotion, visual: tuple[np.ndarray, np.ndarray], T_world_object: np.ndarray,
                    camera_position: np.ndarray, hand_points: int = 400) -> float:  # fmt: skip
    """The share of the hand's capsule axes (5 points on each) the camera sees past the object at
    the grasp (the first frame the hand holds it: ``phase`` 2), by casting rays (open3d) from the
    camera at the object's mesh where it rests."""
    import open3d as o3d

    k = int(np.argmax(motion.phase >= 2))
    h = motion.hand
    model = HandModel(n_points=hand_points, dtype=torch.float64)
    A, B = hand_segments(model, h.global_orient[k : k + 1], h.transl[k : k + 1], h.pose[k : k + 1])
    pts = np.concatenate([A[0] + t * (B[0] - A[0]) for t in np.linspace(0.0, 1.0, 5)])
    v, f = visual
    world = np.asarray(v, np.float64) @ T_world_object[:3, :3].T + T_world_object[:3, 3]
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(world.astype(np.float32)), o3d.core.Tensor(np.asarray(f, np.uint32)))
    d = pts - camera_position
    dist = np.linalg.norm(d, axis=1)
    rays = np.hstack([np.repeat(camera_position[None], len(pts), 0), d / dist[:, None]]).astype(np.float32)
    t_hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    return float(np.mean(t_hit >= dist - 0.005))


def plan_demonstration(
    strategy: GraspStrategy,
    visual: tuple[np.ndarray, np.ndarray],
    parts,
    T_world_object: np.ndarray,
    cfg: VideoConfig,
    seed: int,
) -> tuple[DemoMotion, Grasp]:
    """The demonstrator's clean plan, not rendered: the grasp synthesized for ``strategy`` and the
    motion approach → pre-shape → close → lift (what GroundTruth calls ``clean``; PIOM pretrains on it)."""
    mesh = trimesh.Trimesh(*visual, process=False)
    pts, fi = trimesh.sample.sample_surface(mesh, 6000, seed=seed)
    surface = (np.asarray(pts), np.asarray(mesh.face_normals[fi]))
    # the table plane (world z = 0) in the object frame, for an object resting near upright
    table_in_object = -float(T_world_object[2, 3]) / max(float(T_world_object[2, 2]), 0.5)
    hand = HandModel(n_points=cfg.hand_points)
    grasp = synthesize_grasp(strategy, parts, surface, table_in_object, seed, cfg.grasp, hand)
    open_pose = JointLimits(dtype=torch.float64).flexion_pose(0.05).numpy()
    motion = demo_motion(
        grasp,
        T_world_object,
        cfg.duration,
        cfg.fps,
        cfg.phases,
        cfg.approach_distance,
        cfg.lift_height,
        open_pose,
    )
    return motion, grasp


def make_demonstration(
    strategy: GraspStrategy,
    visual: tuple[np.ndarray, np.ndarray],
    parts,
    T_world_object: np.ndarray,
    T_world_camera: np.ndarray,
    scene_cfg: SceneConfig,
    cfg: VideoConfig,
    seed: int,
) -> Demonstration:
    """Synthesize the grasp, the motion (:func:`plan_demonstration`), render it and add the configured defects.

    With ``cfg.visible_sense``, a strategy whose approach either sense serves (``either_sense``: a
    body wrapped from the side) is planned both ways, and the demonstrator keeps the one whose hand
    the camera sees more of at the grasp (:func:`hand_visibility`), as a person filming a
    demonstration keeps the hand in view: on the sugar box the default sense hid 56 % of the hand
    behind the box, and its parse lost the hand as it closed (MPJPE 10 → 55 mm).
    """
    motion, grasp = plan_demonstration(strategy, visual, parts, T_world_object, cfg, seed)
    seen: dict[str, float | bool] = {}
    if strategy.either_sense and cfg.visible_sense:
        other = replace(strategy, approach=tuple(-float(a) for a in strategy.approach))
        motion_o, grasp_o = plan_demonstration(other, visual, parts, T_world_object, cfg, seed)
        cam = T_world_camera[:3, 3]
        v, v_o = (hand_visibility(m, visual, T_world_object, cam, cfg.hand_points) for m in (motion, motion_o))
        flip = v_o > v + VISIBILITY_MARGIN
        if flip:
            motion, grasp, strategy, v, v_o = motion_o, grasp_o, other, v_o, v
        seen = {"hand_visible_at_grasp": v, "hand_visible_at_grasp_other_sense": v_o, "approach_sense_flipped": flip}
    rng = np.random.default_rng(seed)
    approach_world = T_world_object[:3, :3] @ np.asarray(strategy.approach)
    rendered, cams, scale = apply_defects(motion, T_world_camera, approach_world, cfg.defects, rng)
    hand64 = HandModel(n_points=cfg.hand_points, dtype=torch.float64)
    segs = hand_segments(hand64, rendered.hand.global_orient, rendered.hand.transl, rendered.hand.pose)
    radii = hand64.capsule_radii.numpy()
    scale_arg = scale if cfg.defects.object_scale_drift > 0 else None
    clip = render_clip(
        visual,
        scene_cfg,
        T_world_camera,
        rendered.object.T_object,
        segs,
        radii,
        object_scale=scale_arg,
        camera_poses=cams,
    )
    gain = 1.0 + rng.normal(0.0, cfg.defects.flicker, len(clip.rgb))
    rgb = np.clip(clip.rgb.astype(np.float32) * gain[:, None, None, None], 0, 255).astype(np.uint8)
    metrics = {f"grasp_{k}": v for k, v in grasp.metrics.items()}
    metrics.update(seen)
    metrics.update(
        frames=len(rgb),
        lift_m=float(motion.object.T_object[-1, 2, 3] - motion.object.T_object[0, 2, 3]),
    )
    return Demonstration(rgb, clip.depth, cfg.fps, motion, rendered, cams, scale, grasp, metrics)
