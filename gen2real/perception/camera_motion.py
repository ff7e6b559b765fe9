"""Camera motion from the static background, with KISS-ICP (Vizzo et al., RA-L 2023).

A generated video's camera drifts. The background (every valid pixel away from the hand and
the object: table, props, floor) is static, so registering each frame's background cloud gives
the pose of its camera in the first frame's camera, ``T_cam0_camt``. Two modes:

* ``keyframe`` (default): KISS-ICP's voxel hash map holds the first frame's background and each
  frame is registered to it with KISS-ICP's robust (Geman-McClure) point-to-point ICP, from the
  previous frame's estimate, coarse to fine. A generated clip films one static scene with a
  small drift, so registering to one keyframe accumulates no odometry drift.
* ``odometry``: KISS-ICP's own pipeline (local map of the previous frames, adaptive threshold,
  constant-velocity prior optional) for clips whose camera travels away from the first view.

Each KISS-ICP estimate is then refined against the first frame's full background by generalized
ICP (Segal et al., RSS 2009; open3d), which fits local plane covariances and so pins the
sliding directions that point-to-point ICP leaves loose (``refine: gicp``; measured on a clean
render with a 1 cm / 1° drift: KISS-ICP alone 0.2-5 mm off, refined 0.03-0.2 mm).

The points KISS-ICP registers are a normal-space sample of the background: a table scene is mostly two
parallel planes (table top, floor) along which ICP slides; the few points on props and edges
that stop the sliding must not be drowned by them. The background depth is first smoothed
(``smooth_px``, over background pixels only): a depth network's per-pixel noise (1 % of the depth,
~1 cm at the table) otherwise corrupts GICP's local planes (measured, emulated network depth, a
1 cm / 1° drift: camera error 3.2 mm unsmoothed, 1.8 mm at σ = 1 px; on clean rendered depth
σ = 1 px costs 0.19 → 0.75 mm).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from gen2real.config.schema import CameraMotionConfig
from gen2real.geometry.camera import backproject, smooth_depth


@dataclass
class CameraMotion:
    T_cam0_cam: np.ndarray  # (T, 4, 4) each frame's camera in the first frame's
    points: np.ndarray  # (T,) background points registered per frame
    seconds: float


def normal_space_sample(points: np.ndarray, n: int, bins: int, rng: np.random.Generator) -> np.ndarray:
    """At most ``n`` points drawn evenly over their normals' directions (Rusinkiewicz & Levoy,
    "Efficient variants of the ICP algorithm", 2001)."""
    if len(points) <= n:
        return points
    from gen2real.open3d_serial import o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)).voxel_down_sample(0.006)
    points = np.asarray(pcd.points)
    if len(points) <= n:
        return points
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.02, max_nn=20))
    normals = np.asarray(pcd.normals)
    normals *= np.where((normals * points).sum(1) > 0, -1.0, 1.0)[:, None]  # toward the camera
    key = np.floor((normals + 1.0) / 2.0 * bins).clip(0, bins - 1).astype(int) @ np.array([bins * bins, bins, 1])
    order = rng.permutation(len(points))
    key = key[order]
    uniq, inv = np.unique(key, return_inverse=True)
    per_bin = max(1, n // len(uniq))
    sort = np.argsort(inv, kind="stable")
    starts = np.searchsorted(inv[sort], np.arange(len(uniq)))
    rank = np.zeros(len(key), int)  # each point's rank inside its bin, in the random order
    rank[sort] = np.arange(len(key)) - starts[inv[sort]]
    return points[order[rank < per_bin]]


def _background_points(depth, K, mask, s: CameraMotionConfig, i: int) -> np.ndarray:
    depth = smooth_depth(depth, s.smooth_px, mask)  # a depth network's per-pixel noise, background only
    pts = backproject(depth, K, mask & (depth < s.max_range) & (depth > s.min_range))
    if len(pts) < s.min_points:
        raise ValueError(
            f"frame {i}: only {len(pts)} static background points (need {s.min_points}); the camera motion "
            "cannot be estimated (is the view filled by the hand or the object?)"
        )
    return pts


def _refine_gicp(depth, K, background, T, s: CameraMotionConfig) -> np.ndarray:
    from gen2real.open3d_serial import o3d

    reg = o3d.pipelines.registration

    def cloud(i):
        pts = _background_points(depth[i], K, background[i], s, i)
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)).voxel_down_sample(s.refine_voxel)
        # plane-like covariances (GICP's own regularisation), computed once per cloud, not per call
        pcd.estimate_covariances(o3d.geometry.KDTreeSearchParamKNN(20))
        C = np.asarray(pcd.covariances)
        _, V = np.linalg.eigh(C)
        C = (V * np.array([1e-3, 1.0, 1.0])) @ V.transpose(0, 2, 1)
        pcd.covariances = o3d.utility.Matrix3dVector(C)
        return pcd

    target = cloud(0)
    out = T.copy()
    rng = np.random.default_rng(0)
    for i in range(1, len(depth)):
        src = cloud(i)
        if len(src.points) > s.refine_points:  # the queries cost per source point; the target stays whole
            src = src.select_by_index(np.sort(rng.choice(len(src.points), s.refine_points, replace=False)).tolist())
        Ti = T[i]
        for thr in s.refine_thresholds:
            Ti = reg.registration_generalized_icp(src, target, thr, Ti, reg.TransformationEstimationForGeneralizedICP(),
                                                  reg.ICPConvergenceCriteria(max_iteration=30)).transformation  # fmt: skip  # noqa: E501
        if np.all(np.isfinite(Ti)):  # else keep KISS-ICP's estimate
            out[i] = Ti
    return out


def estimate_camera_motion(depth: np.ndarray, K: np.ndarray, background: list[np.ndarray],
                           settings: CameraMotionConfig, seed: int = 0, progress=None) -> CameraMotion:  # fmt: skip
    """Each frame's camera pose in the first frame's, from metric ``depth`` (T, H, W) and the
    per-frame static ``background`` masks."""
    t0 = time.perf_counter()
    s = settings
    rng = np.random.default_rng(seed)
    poses, counts = [], []
    if s.mode == "keyframe":
        from kiss_icp.mapping import VoxelHashMap
        from kiss_icp.registration import Registration

        keyframe = VoxelHashMap(voxel_size=s.voxel_size, max_distance=10 * s.max_range, max_points_per_voxel=20)
        keyframe.update(_background_points(depth[0], K, background[0], s, 0), np.eye(4))
        # one thread: on more, KISS-ICP's TBB reductions sum in a different order from call to call and
        # the same registration gives another pose in its last bits (so another artifact id)
        reg = Registration(max_num_iterations=s.max_iterations, convergence_criterion=1e-5, max_num_threads=1)
        T = np.eye(4)
        for i, d in enumerate(depth):
            pts = normal_space_sample(_background_points(d, K, background[i], s, i), s.max_points, s.normal_bins, rng)
            if i > 0:
                for max_dist, kernel in s.schedule:
                    T = reg.align_points_to_map(pts, keyframe, T, max_dist, kernel)
            poses.append(T.copy())
            counts.append(len(pts))
            if progress is not None:
                progress((i + 1) / len(depth))
    elif s.mode == "odometry":
        from kiss_icp.config import KISSConfig
        from kiss_icp.config.config import AdaptiveThresholdConfig, DataConfig, MappingConfig, RegistrationConfig
        from kiss_icp.kiss_icp import KissICP

        cfg = KISSConfig(
            data=DataConfig(max_range=s.max_range, min_range=s.min_range, deskew=False),
            mapping=MappingConfig(voxel_size=s.voxel_size),
            registration=RegistrationConfig(max_num_threads=1),  # repeatable, as above
            adaptive_threshold=AdaptiveThresholdConfig(
                initial_threshold=s.initial_threshold, min_motion_th=s.min_motion_th
            ),
        )
        odometry = KissICP(cfg)
        for i, d in enumerate(depth):
            pts = normal_space_sample(_background_points(d, K, background[i], s, i), s.max_points, s.normal_bins, rng)
            if not s.constant_velocity:
                odometry.last_delta = np.eye(4)
            odometry.register_frame(pts, np.zeros(len(pts)))
            poses.append(odometry.last_pose.copy())
            counts.append(len(pts))
            if progress is not None:
                progress((i + 1) / len(depth))
    else:
        raise ValueError(f"camera motion mode {s.mode!r} is not known (keyframe | odometry)")
    T = np.stack(poses)
    T = np.linalg.inv(T[0]) @ T  # the first frame is the identity
    if s.refine == "gicp":
        T = _refine_gicp(depth, K, background, T, s)
    return CameraMotion(T, np.asarray(counts), time.perf_counter() - t0)
