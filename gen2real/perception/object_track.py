"""Object parsing, default backend: register the known mesh to the first frame's object cloud
and track it frame to frame.

1. **Model:** ``model_points`` points sampled on the mesh surface (object frame) with normals.
2. **First frame** (the first one whose segmented object cloud has ``min_points`` points):
   global registration, open3d FPFH features + RANSAC on ``voxel``-downsampled clouds, tried
   with ``global_restarts`` seeds, each refined by point-to-plane ICP; the candidate with the best
   *score* wins: ICP fitness (the share of observed points within ``inlier_m`` of the model)
   minus the share of model points that would float in free space (projected in front of the
   observed depth by more than ``free_space_m``). Without the free-space term a mirrored pose
   explains the visible side as well as the right one.
3. **Tracking:** each next frame is segmented with the previous pose's silhouette as prior, its
   object cloud gated to ``gate_m`` of the posed model (this removes hand pixels the colour test
   missed), and ICP runs from the previous pose. When the fitness drops under ``refit_fitness``
   the frame is globally re-registered and the better candidate kept.
4. **Validity:** a frame is invalid (its pose is the last valid one, flagged) when it has too few
   object points, its best fitness is under ``min_fitness``, its pose jumps more than
   ``max_jump_m`` / ``max_jump_deg`` from the last valid pose in one frame, or its segment covers
   less than ``min_visible`` of the posed mesh's silhouette (*occluded*: the hand in front of the
   object leaves a sliver whose depth, blurred with the hand's at the occluding edge, pulls the
   registration off: a 5.7 cm cube behind a hand reaching over it drifted 30° in the tracker while
   it stood still). The align stage fills invalid frames (held, or carried by the gripping hand:
   :mod:`gen2real.perception.gaps`). A video whose object is never found raises
   :class:`ObjectNotFoundError`.

Poses are ``T_camera_object`` of each frame's own camera; the align stage puts them in the world.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from gen2real.config.schema import ObjectParseConfig
from gen2real.geometry.camera import backproject, project_mask
from gen2real.perception.segment import FrameMasks, Plane, segment_frame
from gen2real.trajectory import ObjectTrajectory


class ObjectNotFoundError(ValueError):
    """No frame of the video shows enough of the object to register its mesh."""


@dataclass(frozen=True, eq=False)
class ObjectTrack:
    """The tracked object and how each frame was registered.

    Args:
        trajectory: the object, camera frame (``T_object`` = ``T_camera_object``, ``valid``, ICP
            ``fitness``).
        rmse: (T,) m, ICP inlier RMSE (inf where no pose was found).
        free_space: (T,) share of the posed model's points in front of the observed depth.
        visible: (T,) share of the posed model's silhouette the object's segment covers (0 where
            no pose was found).
        method: per frame, how its pose was found (``global``, ``icp``, ``reregistered``, ...).
        clouds: per frame, the observed object cloud (N_i, 3), camera frame.
        masks: per frame, the segmentation (hand, object, background).
        seconds: wall time of the tracking.
    """

    trajectory: ObjectTrajectory
    rmse: np.ndarray
    free_space: np.ndarray
    method: list[str]
    clouds: list[np.ndarray]
    masks: list[FrameMasks] = field(repr=False, default_factory=list)
    seconds: float = 0.0
    visible: np.ndarray = field(default_factory=lambda: np.zeros(0))


def splat_spacing(vertices: np.ndarray, faces: np.ndarray, n: int) -> float:
    """Twice the mean spacing (m) of ``n`` samples on a mesh's surface: the gap a projected
    silhouette of those samples needs closed (:func:`~gen2real.geometry.camera.project_mask`)."""
    v = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    area = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1).sum()
    return 2.0 * float(np.sqrt(area / n))


def sample_model(vertices: np.ndarray, faces: np.ndarray, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``(points (n, 3), normals (n, 3))`` on the mesh surface, object frame."""
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=False)
    pts, fi = trimesh.sample.sample_surface(mesh, n, seed=seed)
    return np.asarray(pts), np.asarray(mesh.face_normals[fi])


def _pcd(points: np.ndarray, normals: np.ndarray | None = None):
    from gen2real.open3d_serial import o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    if normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(np.asarray(normals, dtype=np.float64))
    return pcd


def _fpfh(pcd, voxel: float):
    from gen2real.open3d_serial import o3d

    if not pcd.has_normals():
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2.5 * voxel, max_nn=30))
        pcd.orient_normals_towards_camera_location(np.zeros(3))
    return o3d.pipelines.registration.compute_fpfh_feature(
        pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100)
    )


class ObjectTracker:
    """Tracks one known mesh through an RGB-D video (see the module docstring)."""

    def __init__(
        self, vertices: np.ndarray, faces: np.ndarray, K: np.ndarray, config: ObjectParseConfig, seed: int = 0
    ):
        self.s = config
        self.seed = seed
        self.K = np.asarray(K, dtype=np.float64)
        self.model, self.model_normals = sample_model(vertices, faces, config.model_points, seed)
        self._model_pcd = _pcd(self.model, self.model_normals)
        self._model_tree = cKDTree(self.model)
        self.spacing = splat_spacing(vertices, faces, len(self.model))
        self._model_down = self._model_pcd.voxel_down_sample(config.voxel)
        self._model_fpfh = _fpfh(self._model_down, config.voxel)

    # -- scoring ----------------------------------------------------------------------------
    def fitness(self, obs: np.ndarray, T_co: np.ndarray) -> tuple[float, float]:
        """Share of observed points within ``inlier_m`` of the posed model, and their RMSE."""
        local = (obs - T_co[:3, 3]) @ T_co[:3, :3]
        d, _ = self._model_tree.query(local, distance_upper_bound=10 * self.s.inlier_m)
        inl = d < self.s.inlier_m
        return float(inl.mean()) if len(d) else 0.0, float(np.sqrt(np.mean(d[inl] ** 2))) if inl.any() else np.inf

    def free_space(self, depth: np.ndarray, T_co: np.ndarray) -> float:
        """Share of the posed model's points that project in front of the observed depth."""
        p = self.model @ T_co[:3, :3].T + T_co[:3, 3]
        z = p[:, 2]
        ok = z > 1e-3
        u = np.round(self.K[0, 0] * p[ok, 0] / z[ok] + self.K[0, 2]).astype(int)
        v = np.round(self.K[1, 1] * p[ok, 1] / z[ok] + self.K[1, 2]).astype(int)
        h, w = depth.shape
        inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        if not inside.any():
            return 1.0
        d = depth[v[inside], u[inside]]
        seen = d > 0
        return float(np.mean(z[ok][inside][seen] < d[seen] - self.s.free_space_m)) if seen.any() else 0.0

    def visible_share(self, mask: np.ndarray, T_co: np.ndarray) -> float:
        """Share of the posed model's silhouette that the object's segment ``mask`` covers."""
        sil = self.silhouette(T_co, mask.shape, dilate=0)
        return float((sil & mask).sum() / sil.sum()) if sil.any() else 0.0

    def silhouette(self, T_co: np.ndarray, shape: tuple[int, int], dilate: int = 4) -> np.ndarray:
        """Mask of the pixels the posed model covers, dilated: the next frame's prior."""
        return project_mask(self.model @ T_co[:3, :3].T + T_co[:3, 3], self.K, shape, dilate, self.spacing)

    # -- registration -----------------------------------------------------------------------
    def icp(self, obs: np.ndarray, T_co: np.ndarray) -> np.ndarray:
        """Point-to-plane ICP of the observed cloud onto the model, from ``T_co``; coarse to fine."""
        from gen2real.open3d_serial import o3d

        reg = o3d.pipelines.registration
        src = _pcd(obs)
        T_oc = np.linalg.inv(T_co)
        for thr in self.s.icp_thresholds:
            res = reg.registration_icp(src, self._model_pcd, thr, T_oc, reg.TransformationEstimationPointToPlane(),
                                       reg.ICPConvergenceCriteria(max_iteration=30))  # fmt: skip
            T_oc = res.transformation
        return np.linalg.inv(T_oc)

    def register(self, obs: np.ndarray, depth: np.ndarray, seed: int) -> tuple[np.ndarray, float]:
        """Global registration (FPFH + RANSAC, several seeds) refined by ICP; ``(T_co, score)``."""
        from gen2real.open3d_serial import o3d

        reg = o3d.pipelines.registration
        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
        s = self.s
        src = _pcd(obs).voxel_down_sample(s.voxel)
        if len(src.points) < 10:
            return np.eye(4), -np.inf
        src_fpfh = _fpfh(src, s.voxel)
        best, best_score = np.eye(4), -np.inf
        for k in range(s.global_restarts):
            o3d.utility.random.seed(seed * 1000 + k)
            res = reg.registration_ransac_based_on_feature_matching(
                src, self._model_down, src_fpfh, self._model_fpfh, True, 1.5 * s.voxel,
                reg.TransformationEstimationPointToPoint(False), 3,
                [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(1.5 * s.voxel)],  # noqa: E501
                reg.RANSACConvergenceCriteria(s.ransac_iterations, 0.999),
            )  # fmt: skip
            T_co = self.icp(obs, np.linalg.inv(res.transformation))
            score = self.score(obs, depth, T_co)
            if score > best_score:
                best, best_score = T_co, score
        return best, best_score

    def coverage(self, obs: np.ndarray, depth: np.ndarray, T_co: np.ndarray) -> float:
        """Share of the posed model's visible points (facing the camera, not hidden behind the
        observed depth) that have an observed point within ``2 inlier_m``: the reverse of the
        fitness. A mesh registered onto a patch of something else explains that patch but leaves
        most of its own visible surface unobserved."""
        p = self.model @ T_co[:3, :3].T + T_co[:3, 3]
        n = self.model_normals @ T_co[:3, :3].T
        z = p[:, 2]
        ok = (z > 1e-3) & ((n * p).sum(1) < 0)
        if not ok.any() or len(obs) == 0:
            return 0.0
        u = np.round(self.K[0, 0] * p[ok, 0] / z[ok] + self.K[0, 2]).astype(int)
        v = np.round(self.K[1, 1] * p[ok, 1] / z[ok] + self.K[1, 2]).astype(int)
        h, w = depth.shape
        inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        d = np.zeros(len(u))
        d[inside] = depth[v[inside], u[inside]]
        visible = inside & (d > 0) & (z[ok] <= d + self.s.free_space_m)  # not behind an occluder
        if not visible.any():
            return 0.0
        dist, _ = cKDTree(obs).query(p[ok][visible], distance_upper_bound=2 * self.s.inlier_m)
        return float(np.isfinite(dist).mean())

    def iou(self, mask: np.ndarray, T_co: np.ndarray, hidden: np.ndarray | None = None,
            depth: np.ndarray | None = None) -> float:  # fmt: skip
        """Intersection over union of a segmented component and the posed model's silhouette
        (pixels ``hidden`` by the hand left out): a mesh registered onto something else of a
        similar size, a prop, leaves part of either outline unexplained. With ``depth``, a
        silhouette pixel outside the component whose observed depth lies within ``iou_depth_m``
        of the posed mesh's nearest surface there matches too: segmentation can split one object
        in two (a sprayer head and its bottle), and the mesh explains both."""
        sil = self.silhouette(T_co, mask.shape, dilate=1)
        if hidden is not None:
            sil &= ~hidden
        matched = mask
        if depth is not None and self.s.iou_depth_m > 0:
            matched = mask | (sil & (np.abs(depth - self.model_depth(T_co, mask.shape)) < self.s.iou_depth_m))
        union = (sil | mask).sum()
        return float((sil & matched).sum() / union) if union else 0.0

    def model_depth(self, T_co: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """(H, W) m, the posed model's nearest surface depth per pixel (inf off it); the gaps
        between its samples closed as its silhouette's are."""
        from scipy import ndimage

        p = self.model @ T_co[:3, :3].T + T_co[:3, 3]
        z = p[:, 2]
        ok = z > 1e-3
        u = np.round(self.K[0, 0] * p[ok, 0] / z[ok] + self.K[0, 2]).astype(int)
        v = np.round(self.K[1, 1] * p[ok, 1] / z[ok] + self.K[1, 2]).astype(int)
        h, w = shape
        inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        zb = np.full(shape, np.inf)
        np.minimum.at(zb, (v[inside], u[inside]), z[ok][inside])
        if ok.any():
            k = int(np.ceil(0.5 * self.K[0, 0] * self.spacing / np.median(z[ok])))
            if k > 0:
                zb = ndimage.minimum_filter(zb, size=2 * k + 1)
        return zb

    def score(self, obs: np.ndarray, depth: np.ndarray, T_co: np.ndarray) -> float:
        """Fitness + coverage − ``free_space_weight`` × free-space share."""
        return (self.fitness(obs, T_co)[0] + self.coverage(obs, depth, T_co)
                - self.s.free_space_weight * self.free_space(depth, T_co))  # fmt: skip

    # -- the video --------------------------------------------------------------------------
    def observe(self, rgb, depth, prior_mask, T_prev, plane: Plane | None, seed: int):
        """One frame's masks and the object's observed cloud (gated to ``T_prev``'s posed mesh)."""
        masks = segment_frame(rgb, depth, self.K, min_height=self.s.min_height, object_prior=prior_mask,
                              plane=plane, seed=seed)  # fmt: skip
        obs = backproject(depth, self.K, masks.object)
        if T_prev is not None and len(obs):
            posed = cKDTree(self.model @ T_prev[:3, :3].T + T_prev[:3, 3])
            d, _ = posed.query(obs, distance_upper_bound=self.s.gate_m)
            obs = obs[np.isfinite(d)]
        if len(obs):
            obs = np.asarray(_pcd(obs).voxel_down_sample(0.5 * self.s.voxel).points)
        return masks, obs

    def choose(self, masks: FrameMasks, depth: np.ndarray, seed: int):
        """The candidate component the mesh registers to best (props stand on the table too):
        ``(masks with that component as the object, its cloud, the best outline IoU seen)``; no
        component whose outline matches: an empty object mask and cloud."""
        from dataclasses import replace

        from scipy import ndimage

        best, best_iou = (-np.inf, masks, np.zeros((0, 3))), 0.0
        hidden = ndimage.binary_dilation(masks.hand, iterations=3) if masks.hand.any() else None
        for comp in masks.candidates:
            obs = backproject(depth, self.K, comp)
            if len(obs) < self.s.min_points:
                continue
            obs = np.asarray(_pcd(obs).voxel_down_sample(0.5 * self.s.voxel).points)
            T, score = self.register(obs, depth, seed)
            iou = self.iou(comp, T, hidden, depth)
            best_iou = max(best_iou, iou)
            if iou < self.s.min_iou:  # the mesh does not match this component's outline
                continue
            score += iou - self.s.off_centre_weight * _off_centre(comp)
            if score > best[0]:
                best = (score, replace(masks, object=comp), obs)
        if best[0] == -np.inf:  # no component looks like the object
            return replace(masks, object=np.zeros_like(masks.object)), np.zeros((0, 3)), best_iou
        return best[1], best[2], best_iou

    def track(self, rgb: np.ndarray, depth: np.ndarray, *, fps: float, progress=None) -> ObjectTrack:
        """Track the object through ``rgb`` (T, H, W, 3) uint8 and metric ``depth`` (T, H, W), m,
        of a video at ``fps``."""
        import time

        t0 = time.perf_counter()
        s = self.s
        n = len(rgb)
        T = np.repeat(np.eye(4)[None], n, 0)
        valid = np.zeros(n, bool)
        fit, rmse, free, vis = np.zeros(n), np.full(n, np.inf), np.ones(n), np.zeros(n)
        method = ["none"] * n
        clouds: list[np.ndarray] = [np.zeros((0, 3))] * n
        masks_out: list[FrameMasks] = []
        T_last: np.ndarray | None = None
        best_iou = 0.0  # the best outline IoU any first-frame candidate reached (for the error message)
        for i in range(n):
            prior = None if T_last is None else self.silhouette(T_last, depth[i].shape)
            masks, obs = self.observe(rgb[i], depth[i], prior, T_last, None, self.seed + i)
            masks_out.append(masks)
            clouds[i] = obs
            if T_last is None and masks.candidates:  # which above-table component is the object?
                masks, obs, iou = self.choose(masks, depth[i], self.seed + i)
                best_iou = max(best_iou, iou)
                masks_out[-1] = masks
                clouds[i] = obs
            if len(obs) < s.min_points:
                method[i] = "too_few_points"
            else:
                if T_last is None:
                    cand, method[i] = self.register(obs, depth[i], self.seed + i)[0], "global"
                else:
                    cand, method[i] = self.icp(obs, T_last), "icp"
                    if self.fitness(obs, cand)[0] < s.refit_fitness:
                        glob, g_score = self.register(obs, depth[i], self.seed + i)
                        if g_score > self.score(obs, depth[i], cand):
                            cand, method[i] = glob, "reregistered"
                f, r = self.fitness(obs, cand)
                fs = self.free_space(depth[i], cand)
                jump_ok = T_last is None or _jump_ok(T_last, cand, s.max_jump_m, s.max_jump_deg)
                vis[i] = self.visible_share(masks.object, cand)
                fit[i], rmse[i], free[i] = f, r, fs
                if f >= s.min_fitness and fs < 0.5 and jump_ok and vis[i] >= s.min_visible:
                    T[i], valid[i], T_last = cand, True, cand
                elif not jump_ok:
                    method[i] += "+jump"
                elif vis[i] < s.min_visible:
                    method[i] += "+occluded"
            if not valid[i] and T_last is not None:
                T[i] = T_last
            if progress is not None:
                progress((i + 1) / n)
        if not valid.any():
            raise ObjectNotFoundError(
                f"the object was never found in the {n} frames (segmented object points per frame: max "
                f"{max(len(c) for c in clouds)}, need {s.min_points}; best fitness {fit.max():.2f}, need "
                f"{s.min_fitness}; best outline IoU of an above-table component with the registered mesh "
                f"{best_iou:.2f}, need parse.object.min_iou={s.min_iou}): does the video "
                "show the object named, on a table, in view?"
            )
        first = int(np.argmax(valid))
        T[:first] = T[first]  # frames before the object was found: its first pose, flagged invalid
        track = ObjectTrajectory(T, fps, "camera", valid, fit)
        return ObjectTrack(track, rmse, free, method, clouds, masks_out, time.perf_counter() - t0, vis)


def _off_centre(mask: np.ndarray) -> float:
    """0 for a component centred in the image, 1 at a corner; +1 if it touches the border (cut
    off, as background props at the edge of a view are; the video is framed on its object)."""
    h, w = mask.shape
    v, u = np.nonzero(mask)
    d = np.hypot((u.mean() - (w - 1) / 2) / (w / 2), (v.mean() - (h - 1) / 2) / (h / 2)) / np.sqrt(2)
    border = u.min() == 0 or v.min() == 0 or u.max() == w - 1 or v.max() == h - 1
    return float(d + border)


def _jump_ok(T_a: np.ndarray, T_b: np.ndarray, max_m: float, max_deg: float) -> bool:
    dt = np.linalg.norm(T_a[:3, 3] - T_b[:3, 3])
    dr = np.degrees(Rotation.from_matrix(T_a[:3, :3].T @ T_b[:3, :3]).magnitude())
    return bool(dt <= max_m and dr <= max_deg)
