"""Stage 4, align: hand poses refined against the depth with ICP, camera motion removed, and
hand and object expressed in the Scene's world frame.

1. **Hand ICP** (the paper's refinement of HaMeR's RGB-only poses): the fitted hand's skin points
   that face the camera are registered to the frame's hand cloud by point-to-point ICP (open3d);
   the rigid correction is applied to the wrist and keypoints when it lowers the mean distance
   and stays under ``2 hand_icp_threshold`` / 10°.
2. **Camera motion** (:mod:`gen2real.perception.camera_motion`, KISS-ICP) on the static
   background: every valid pixel off the hand's skin mask and the object's projected mesh.
3. **World frame:** ``T_world_cam(t) = T_world_cam0 · T_cam0_cam(t)``, the first frame's camera
   being the Scene's (the video starts from the Scene image).
4. **Unseen object frames** (:mod:`gen2real.perception.gaps`): held where nothing grips the
   object, carried with the wrist once the gripping hand lifts it (``carry``, ``grip_m``, ``lift_m``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch
from scipy import ndimage
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from gen2real.config.schema import AlignConfig
from gen2real.geometry.camera import backproject, project_mask
from gen2real.hand import HandModel, HandShape
from gen2real.perception.camera_motion import CameraMotion, estimate_camera_motion
from gen2real.perception.gaps import CARRIED, HELD, SEEN, fill_object_gaps
from gen2real.perception.hand_fit import hand_cloud
from gen2real.perception.object_track import sample_model, splat_spacing
from gen2real.perception.segment import skin_mask
from gen2real.trajectory import HandTrajectory, ObjectTrajectory


@dataclass(frozen=True, eq=False)
class Aligned:
    """The hand and the object in the Scene's world frame, and how they got there.

    Args:
        hand: world frame, ICP-corrected (its ``valid``, ``confidence`` and pose the parse's).
        object: world frame.
        T_world_camera: (T, 4, 4) the estimated camera of each frame.
        hand_points, object_points: per frame, the observed clouds (N_i, 3) float32, world frame.
        icp: the hand ICP's figures (frames corrected, mean gain in mm).
        camera: the camera motion estimate (``T_cam0_cam``).
        object_fill: per frame, where the object's pose comes from (``seen``, ``held``, ``carried``).
        seconds: wall times of the parts (hand ICP, camera motion, total).
    """

    hand: HandTrajectory
    object: ObjectTrajectory
    T_world_camera: np.ndarray
    hand_points: list[np.ndarray]
    object_points: list[np.ndarray]
    icp: dict
    camera: CameraMotion
    seconds: dict
    object_fill: tuple[str, ...] = ()


def _rigid(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ T[:3, :3].T + T[:3, 3]


def _hand_icp(skin: np.ndarray, normals: np.ndarray, obs: np.ndarray, thr: float) -> tuple[np.ndarray, float, float]:
    """Rigid correction of the camera-facing skin points onto the observed cloud; (T, before, after)."""
    from gen2real.open3d_serial import o3d

    facing = (normals * skin).sum(1) < 0
    src_pts = skin[facing] if facing.sum() >= 20 else skin
    reg = o3d.pipelines.registration
    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(src_pts))
    tgt = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(obs))
    tree = cKDTree(src_pts)
    before = float(np.mean(np.minimum(tree.query(obs)[0], thr)))
    res = reg.registration_icp(src, tgt, thr, np.eye(4), reg.TransformationEstimationPointToPoint(),
                               reg.ICPConvergenceCriteria(max_iteration=30))  # fmt: skip
    T = res.transformation
    after = float(np.mean(np.minimum(cKDTree(_rigid(T, src_pts)).query(obs)[0], thr)))
    return T, before, after


def align_interaction(rgb, depth, K, T_world_cam0, hand: HandTrajectory, obj: ObjectTrajectory, mesh,
                      cfg: AlignConfig, seed: int = 0, progress=None) -> Aligned:  # fmt: skip
    """Align a parsed camera-frame ``hand`` and ``obj`` into the world (see the module docstring).

    Args:
        rgb: (T, H, W, 3) uint8 frames; depth: (T, H, W) metric depth, m; K: (3, 3) intrinsics.
        T_world_cam0: (4, 4) the Scene's camera, the first frame's.
        hand, obj: the parse, camera frame (records of them work too).
        mesh: the object's ``(vertices, faces)``, object frame, m.
    """
    n = len(depth)
    if hand.frame != "camera" or obj.frame != "camera" or hand.frames != n or obj.frames != n:
        raise ValueError(
            f"align needs camera-frame hand and object trajectories of the video's {n} frames, got a "
            f"{hand.frame}-frame hand of {hand.frames} and a {obj.frame}-frame object of {obj.frames}"
        )
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    K = np.asarray(K, dtype=np.float64)
    model_pts, model_normals = sample_model(*mesh, 1500, seed)
    spacing = splat_spacing(*mesh, len(model_pts))
    hm = HandModel(n_points=300, dtype=torch.float64)
    with torch.no_grad():
        sh = HandShape(
            torch.full((n,), float(hand.scale), dtype=torch.float64), torch.ones((n, 5), dtype=torch.float64)
        )
        out = hm(
            torch.as_tensor(hand.global_orient), torch.as_tensor(hand.pose), torch.as_tensor(hand.transl), shape=sh
        )
        skin, normals = out.points.numpy(), hm.skin_normals(out).numpy()
    T_fix = np.repeat(np.eye(4)[None], n, axis=0)  # the hand ICP's correction of each frame, camera frame
    hand_clouds, obj_clouds, background = [], [], []
    applied, gain = 0, []
    for i in range(n):
        skin_i = ndimage.binary_opening(skin_mask(rgb[i]) & (depth[i] > 0), iterations=1)
        posed = _rigid(obj.T_object[i], model_pts)  # the object's mesh samples, this frame's camera
        footprint = project_mask(posed, K, depth[i].shape, 0, spacing)
        obj_mask = ndimage.binary_dilation(footprint, iterations=1)
        hand_obs = hand_cloud(depth[i], K, skin_i & ~obj_mask, 2000, rng) if skin_i.sum() >= 10 else np.zeros((0, 3))
        if cfg.hand_icp and hand.valid[i] and len(hand_obs) >= 30:
            T, before, after = _hand_icp(skin[i], normals[i], hand_obs, cfg.hand_icp_threshold)
            ang = np.degrees(Rotation.from_matrix(T[:3, :3]).magnitude())
            if after < before and np.linalg.norm(T[:3, 3]) < 2 * cfg.hand_icp_threshold and ang < 10.0:
                T_fix[i] = T
                applied += 1
                gain.append(before - after)
        obj_obs = backproject(depth[i], K, footprint)
        if len(obj_obs):
            d = cKDTree(posed).query(obj_obs)[0]
            obj_obs = obj_obs[d < 0.01]
        hand_clouds.append(hand_obs)
        obj_clouds.append(obj_obs)
        cut = ndimage.binary_dilation(skin_i | obj_mask, iterations=cfg.camera.mask_dilation_px)
        background.append((depth[i] > 0) & ~cut)
        if progress is not None:
            progress(0.3 * (i + 1) / n)
    t_hand = time.perf_counter() - t0
    cam = estimate_camera_motion(depth, K, background, cfg.camera, seed,
                                 progress=None if progress is None else (lambda f: progress(0.3 + 0.7 * f)))  # fmt: skip  # noqa: E501
    T_wc = np.asarray(T_world_cam0, dtype=np.float64) @ cam.T_cam0_cam
    hand_w = hand.transformed(T_wc @ T_fix, "world")
    obj_w = obj.transformed(T_wc, "world")
    if cfg.carry:
        obj_w, fill = fill_object_gaps(hand_w, obj_w, model_pts, model_normals, cfg.grip_m, cfg.lift_m)
    else:
        fill = [SEEN if v else HELD for v in obj_w.valid]

    def world(clouds):
        out = []
        for i, c in enumerate(clouds):
            if len(c) > cfg.cloud_points:
                c = c[rng.choice(len(c), cfg.cloud_points, replace=False)]
            out.append(_rigid(T_wc[i], c).astype(np.float32))
        return out

    icp = {"frames_corrected": applied, "mean_gain_mm": float(np.mean(gain) * 1000) if gain else 0.0}
    return Aligned(hand_w, obj_w, T_wc, world(hand_clouds), world(obj_clouds), icp, cam,
                   {"hand_icp": t_hand, "camera_motion": cam.seconds, "total": time.perf_counter() - t0},
                   tuple(fill))  # fmt: skip


def align_metrics(al: Aligned) -> dict:
    """What the InteractionTrajectory's manifest reports of an alignment (mm, degrees)."""
    n = al.hand.frames
    cam_t = np.linalg.norm(al.camera.T_cam0_cam[:, :3, 3], axis=1)
    cam_r = np.degrees(Rotation.from_matrix(al.camera.T_cam0_cam[:, :3, :3]).magnitude())
    return {
        "frames": n,
        "hand_valid_fraction": float(np.mean(al.hand.valid)),
        "object_valid_fraction": float(np.mean(al.object.valid)),
        "object_held_frames": al.object_fill.count(HELD),
        "object_carried_frames": al.object_fill.count(CARRIED),
        "hand_icp_frames": al.icp["frames_corrected"],
        "hand_icp_mean_gain_mm": al.icp["mean_gain_mm"],
        "camera_translation_mm_max": float(cam_t.max() * 1000),
        "camera_translation_mm_final": float(cam_t[-1] * 1000),
        "camera_rotation_deg_max": float(cam_r.max()),
        "seconds_per_frame": al.seconds["total"] / n,
    }
