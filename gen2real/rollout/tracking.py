"""The object's pose for the policy from the project's own tracker on the twin's RGB-D camera
(``rollout.object_source=tracker``): closed loop on perception.

Each policy step the twin's camera (the scene's, where the video was shot from) renders depth. The
robot's own pixels are removed as a real cell removes them, by drawing the robot's geometry at its
known joint angles (a self-filter: here MuJoCo's segmentation of the robot's geoms), the table by
its plane (points under ``table_margin_m`` above it); what is left within ``crop_m`` of the last
pose is the object's cloud. The first frame of a trial is registered globally
(:meth:`~gen2real.perception.object_track.ObjectTracker.register`: FPFH + RANSAC + ICP against the
mesh), each next frame by ICP from the last pose; velocities are the poses' finite differences over
the control period. A frame with too few object points (the hand covers the object) keeps the last
pose, as the parse stage's tracker does. The first frame also tries ICP from the object's rest pose,
which the flow knows: a symmetric object is registered in the pose equivalent to it, not flipped.
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from gen2real.config.schema import ObjectParseConfig
from gen2real.geometry.camera import backproject, intrinsics_from_fovy
from gen2real.sim.scene_model import CAMERA


class TwinObjectTracker:
    """``(env, state) -> (T_world_object, v_object)`` for :class:`~gen2real.rollout.twin.TwinEnv`."""

    def __init__(self, config: ObjectParseConfig | None = None, table_margin_m: float = 0.004, crop_m: float = 0.12,
                 seed: int = 0):  # fmt: skip
        self.cfg = config or ObjectParseConfig()
        self.table_margin_m, self.crop_m, self.seed = table_margin_m, crop_m, seed
        self.tie = 0.05  # scores within this explain the view equally (a symmetric object: any of its poses)
        self._env = None
        self.errors: list[tuple[float, float]] = []  # per estimate: position (m) and rotation (deg) error
        self.lost = 0

    def _setup(self, env) -> None:
        from gen2real.perception.object_track import ObjectTracker

        m = env.model
        cam = env.task.scene.camera
        fx, fy, cx, cy = intrinsics_from_fovy(cam.width, cam.height, cam.fovy_deg)
        self.K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
        verts, faces = env.task.obj.visual
        self.tracker = ObjectTracker(verts, faces, self.K, self.cfg, seed=self.seed)
        self.renderer = mujoco.Renderer(m, height=cam.height, width=cam.width)
        robot = {b for b in range(m.nbody) if m.body(b).name.startswith(("robot_", "ur5e_"))}
        self.robot_geoms = np.array([g for g in range(m.ngeom) if int(m.geom_bodyid[g]) in robot])
        self.T_world_camera = env.twin.T_world_camera
        self.zfar = cam.zfar
        self._env = env
        self._trial = None

    def _cloud(self, env) -> np.ndarray:
        r, d = self.renderer, env.data
        r.enable_depth_rendering()
        r.update_scene(d, camera=CAMERA)
        depth = r.render().astype(np.float32)
        r.disable_depth_rendering()
        r.enable_segmentation_rendering()
        r.update_scene(d, camera=CAMERA)
        seg = r.render()
        r.disable_segmentation_rendering()
        robot = np.isin(seg[..., 0], self.robot_geoms) & (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM))
        depth[~np.isfinite(depth) | (depth >= 0.999 * self.zfar)] = 0.0
        pts = backproject(depth, self.K, (depth > 0) & ~robot)
        world = pts @ self.T_world_camera[:3, :3].T + self.T_world_camera[:3, 3]
        keep = world[:, 2] > self.table_margin_m
        depth[robot] = 0.0  # the robot is not free space the object could be in front of
        return pts[keep], world[keep], depth

    def _first(self, obs: np.ndarray, depth: np.ndarray, T_prior: np.ndarray) -> np.ndarray:
        """The first frame's pose: global registration, and ICP from the pose the flow already
        knows (the object's rest pose); the better score wins, and where the two explain the view
        equally (a symmetric object), the one nearer the prior."""
        T_glob, s_glob = self.tracker.register(obs, depth, self.seed)
        T_icp = self.tracker.icp(obs, T_prior)
        s_icp = self.tracker.score(obs, depth, T_icp)
        if s_glob > s_icp + self.tie:
            return T_glob
        return T_icp

    def __call__(self, env, state: dict) -> tuple[np.ndarray, np.ndarray]:
        if self._env is not env:
            self._setup(env)
        trial = id(env._ep)
        cam_pts, world, depth = self._cloud(env)
        Tc = np.linalg.inv(self.T_world_camera)
        if self._trial != trial:  # a new trial: find the object on the table
            self._trial, self._T, self._v = trial, None, np.zeros(6)
            T0 = env.task.T_world_object0
            near = np.linalg.norm(world[:, :2] - T0[:2, 3], axis=1) < 2 * self.crop_m
            obs = cam_pts[near]
            if len(obs) < self.cfg.min_points:
                raise RuntimeError(f"the tracker sees only {len(obs)} object points in the twin's first frame")
            obs = _down(obs, 0.5 * self.cfg.voxel)
            T_co = self._first(obs, depth, Tc @ T0)
            T_wo = self.T_world_camera @ T_co
        else:
            prev = self._T
            near = np.linalg.norm(world - prev[:3, 3], axis=1) < self.crop_m
            obs = cam_pts[near]
            if len(obs) < self.cfg.min_points:
                self.lost += 1
                T_wo = prev
            else:
                T_co = self.tracker.icp(_down(obs, 0.5 * self.cfg.voxel), Tc @ prev)
                T_wo = self.T_world_camera @ T_co
        dt = 1.0 / env.cfg.control_hz
        if self._T is not None:
            lin = (T_wo[:3, 3] - self._T[:3, 3]) / dt
            ang = Rotation.from_matrix(T_wo[:3, :3] @ self._T[:3, :3].T).as_rotvec() / dt
            self._v = np.concatenate([lin, ang])
        self._T = T_wo
        true = state["T_object"]
        self.errors.append((float(np.linalg.norm(T_wo[:3, 3] - true[:3, 3])),
                            float(np.degrees(Rotation.from_matrix(T_wo[:3, :3].T @ true[:3, :3])
                                             .magnitude()))))  # fmt: skip
        return T_wo.copy(), self._v.copy()


def _down(points: np.ndarray, voxel: float) -> np.ndarray:
    from gen2real.open3d_serial import o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    return np.asarray(pcd.voxel_down_sample(voxel).points)
