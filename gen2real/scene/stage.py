"""Stage 0 (scene): place the object on the table at a seeded random pose, let it settle
under gravity, and render the first RGB-D frame from the configured camera.

The object keeps the upright of its YCB scan (the mesh's z axis up, as it rested on the
scanner's turntable), gets a random yaw and table position from ``placement``, and is dropped
``drop_height`` above the table; MuJoCo then settles it on its convex collision parts, so the
recorded pose is one the simulator itself holds at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from artifacts_schema import CameraModel, SceneRecord
from gen2real.config.schema import SceneConfig
from gen2real.geometry.camera import intrinsics_from_fovy, look_at_optical, spherical_eye
from gen2real.geometry.transforms import (
    from_mujoco_pose,
    mujoco_quat,
    transform_points,
    yaw_transform,
)
from gen2real.sim.render import OPTICAL_TO_MUJOCO, Camera, SceneRenderer
from gen2real.sim.scene_model import CAMERA, OBJECT_BODY, ObjectBody, build_table_scene

SCENE_STAGE_VERSION = "2"


@dataclass(frozen=True)
class SceneResult:
    record: SceneRecord
    metrics: dict[str, float]


def sample_placement(parts, cfg: SceneConfig, seed: int) -> np.ndarray:
    """``T_world_object`` before settling: random yaw and (x, y), lowest part point at the drop height."""
    rng = np.random.default_rng(seed)
    p = cfg.placement
    yaw = np.deg2rad(rng.uniform(*p.yaw_range_deg))
    xy = np.array([rng.uniform(*p.x_range), rng.uniform(*p.y_range)])
    T = yaw_transform(yaw, np.zeros(3))
    z_min = min(transform_points(T, v)[:, 2].min() for v, _ in parts)
    T[:3, 3] = [xy[0], xy[1], p.drop_height - z_min]
    return T


#: the largest tilt (deg) of a perceived pose from one of the object's stable resting poses that
#: :func:`settle_on_table` takes for perception's error and removes
SNAP_TILT_DEG = 20.0


def snap_upright(obj: ObjectBody, T: np.ndarray, max_tilt_deg: float = SNAP_TILT_DEG) -> np.ndarray:
    """``T`` turned, by the smallest rotation about its origin, onto the nearest of the object's
    stable resting poses (trimesh's, on the hull of its collision parts) when it is tilted from it
    by at most ``max_tilt_deg``; else ``T`` as it is. An object resting on a table rests on one of
    them: a few degrees of tilt in a perceived pose are perception's error, and on a tall box (the
    sugar box tips at 15.6 degrees) enough to topple it before the hand arrives."""
    import trimesh
    from scipy.spatial.transform import Rotation

    hull = trimesh.convex.convex_hull(np.vstack([np.asarray(v) for v, _ in obj.parts]))
    poses, _ = trimesh.poses.compute_stable_poses(hull, n_samples=1, threshold=0.0)
    R = np.asarray(T, dtype=np.float64)[:3, :3]
    up = np.array([0.0, 0.0, 1.0])
    resting_ups = np.array([S[:3, :3].T @ up for S in poses])  # object-frame directions up in each pose
    believed = resting_ups @ (R.T @ up)
    best = int(np.argmax(believed))
    if np.degrees(np.arccos(np.clip(believed[best], -1.0, 1.0))) > max_tilt_deg:
        return np.asarray(T, dtype=np.float64).copy()
    fix, _ = Rotation.align_vectors([up], [R @ resting_ups[best]])
    out = np.asarray(T, dtype=np.float64).copy()
    out[:3, :3] = fix.as_matrix() @ R
    return out


def settle_on_table(obj: ObjectBody, cfg: SceneConfig, T_start: np.ndarray, snap: bool = False) -> np.ndarray:
    """Where an object put at ``T_start`` comes to rest: (``snap``: turned onto its nearest stable
    resting pose, :func:`snap_upright`), raised (or lowered) so its lowest part point is
    ``drop_height`` above the table, then settled by MuJoCo for ``settle_seconds``. A pose
    perception estimated sits a few millimetres in or above the table and a few degrees off; the
    simulation needs one it holds at rest."""
    T = snap_upright(obj, T_start) if snap else np.asarray(T_start, dtype=np.float64).copy()
    z_min = min(transform_points(T, v)[:, 2].min() for v, _ in obj.parts)
    T[2, 3] += cfg.placement.drop_height - z_min
    model = build_table_scene(obj, cfg).compile()
    data = mujoco.MjData(model)
    qadr = model.jnt_qposadr[model.body(OBJECT_BODY).jntadr[0]]
    data.qpos[qadr : qadr + 3] = T[:3, 3]
    data.qpos[qadr + 3 : qadr + 7] = mujoco_quat(T[:3, :3])
    mujoco.mj_forward(model, data)
    settle(model, data, obj, cfg)
    quat = data.qpos[qadr + 3 : qadr + 7].copy()
    return from_mujoco_pose(data.qpos[qadr : qadr + 3].copy(), quat / np.linalg.norm(quat))


def settle(model: mujoco.MjModel, data: mujoco.MjData, obj: ObjectBody, cfg: SceneConfig) -> tuple[int, float]:
    """Step the scene ``settle_seconds``, then on while the object still moves faster than
    ``settle_speed_mps`` anywhere (checked every 10 steps), up to ``settle_max_seconds``:
    ``(steps, the fastest point's speed at the end, m/s)``."""
    dadr = model.jnt_dofadr[model.body(OBJECT_BODY).jntadr[0]]
    size = max(float(np.abs(v).max()) for v, _ in obj.parts)  # a bound on its points' distance from its frame

    def speed() -> float:
        v = data.qvel[dadr : dadr + 6]
        return float(np.linalg.norm(v[:3]) + np.linalg.norm(v[3:]) * size)

    n = round(cfg.settle_seconds / cfg.timestep)
    for _ in range(n):
        mujoco.mj_step(model, data)
    n_max = max(n, round(cfg.settle_max_seconds / cfg.timestep))
    while n < n_max and speed() > cfg.settle_speed_mps:
        for _ in range(10):
            mujoco.mj_step(model, data)
        n += 10
    return n, speed()


def camera_pose(cfg: SceneConfig, bounds: np.ndarray | None = None) -> np.ndarray:
    """``T_world_camera`` of the optical frame from the spherical camera settings.

    With ``framing: object`` and the object's world ``bounds`` ((2, 3): lowest and highest
    corner), the camera aims at the centre of the box the object and ``headroom_m`` above it
    span, and backs off along its viewing direction from ``distance`` until every corner of
    that box projects inside the image less ``margin`` on each side (or ``max_distance``). A
    tall bottle on the fixed camera was cut by the image's top edge, and so was the hand that
    grasps it from above: the wrist out of view, its fit came out reversed."""
    c = cfg.camera
    if c.framing == "fixed" or bounds is None:
        eye = spherical_eye(np.asarray(c.look_at), c.distance, c.elevation_deg, c.azimuth_deg)
        return look_at_optical(eye, np.asarray(c.look_at))
    lo, hi = np.asarray(bounds, dtype=np.float64)
    hi = hi + np.array([0.0, 0.0, c.headroom_m])
    target = (lo + hi) / 2
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    fx, fy, cx, cy = intrinsics_from_fovy(c.width, c.height, c.fovy_deg)
    m = c.margin
    for d in np.arange(c.distance, c.max_distance + 1e-9, 0.005):
        T = look_at_optical(spherical_eye(target, d, c.elevation_deg, c.azimuth_deg), target)
        p = transform_points(np.linalg.inv(T), corners)
        if (p[:, 2] <= c.znear).any():
            continue
        u, v = fx * p[:, 0] / p[:, 2] + cx, fy * p[:, 1] / p[:, 2] + cy
        if (u.min() >= m * c.width and u.max() <= (1 - m) * c.width
                and v.min() >= m * c.height and v.max() <= (1 - m) * c.height):  # fmt: skip
            break
    return T


def object_bounds(parts, T_world_object: np.ndarray) -> np.ndarray:
    """(2, 3) world-axis box of the object's collision parts posed at ``T_world_object``."""
    pts = np.concatenate([transform_points(T_world_object, v) for v, _ in parts])
    return np.stack([pts.min(0), pts.max(0)])


def make_scene(
    obj: ObjectBody,
    cfg: SceneConfig,
    seed: int,
    *,
    object_id: str,
    object_name: str,
    collision_asset_id: str,
    source_mesh_sha256: str,
) -> SceneResult:
    """Build, settle and render the scene. Deterministic for a given seed and config."""
    T_place = sample_placement(obj.parts, cfg, seed)
    T_world_camera = camera_pose(cfg, object_bounds(obj.parts, T_place))
    T_cam_mj = T_world_camera.copy()
    T_cam_mj[:3, :3] = T_world_camera[:3, :3] @ OPTICAL_TO_MUJOCO
    spec = build_table_scene(obj, cfg, T_cam_mj)
    model = spec.compile()
    data = mujoco.MjData(model)
    qadr = model.jnt_qposadr[model.body(OBJECT_BODY).jntadr[0]]
    data.qpos[qadr : qadr + 3] = T_place[:3, 3]
    data.qpos[qadr + 3 : qadr + 7] = mujoco_quat(T_place[:3, :3])
    mujoco.mj_forward(model, data)
    n_steps, residual_speed = settle(model, data, obj, cfg)
    pos = data.qpos[qadr : qadr + 3].copy()
    quat = data.qpos[qadr + 3 : qadr + 7].copy()
    quat /= np.linalg.norm(quat)
    T_world_object = from_mujoco_pose(pos, quat)
    # Render exactly the recorded pose (no residual drift between pose and pixels).
    data.qpos[qadr : qadr + 3] = pos
    data.qpos[qadr + 3 : qadr + 7] = quat
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)

    c = cfg.camera
    fx, fy, cx, cy = intrinsics_from_fovy(c.width, c.height, c.fovy_deg)
    with SceneRenderer(model, Camera(CAMERA, c.width, c.height, c.zfar), cfg.render) as r:
        rgb = r.rgb(data)
        depth = r.depth(data)

    tilt = np.degrees(np.arccos(np.clip(T_world_object[2, 2] * T_place[2, 2] + 0.0, -1.0, 1.0)))
    record = SceneRecord(
        object_id=object_id,
        object_name=object_name,
        collision_asset_id=collision_asset_id,
        source_mesh_sha256=source_mesh_sha256,
        object_mass=obj.mass,
        T_world_object=T_world_object,
        T_world_camera=T_world_camera,
        camera=CameraModel(c.width, c.height, fx, fy, cx, cy, c.znear, c.zfar),
        table_height=0.0,
        table_size=tuple(cfg.table.size),
        rgb=rgb,
        depth=depth,
    )
    metrics = {
        "settle_steps": float(n_steps),
        "settle_residual_speed_mps": residual_speed,
        "settle_displacement_m": float(np.linalg.norm(T_world_object[:3, 3] - T_place[:3, 3])),
        "settle_tilt_deg": float(tilt),
        "valid_depth_fraction": float((depth > 0).mean()),
        "object_height_m": float(T_world_object[2, 3]),
    }
    return SceneResult(record=record, metrics=metrics)
