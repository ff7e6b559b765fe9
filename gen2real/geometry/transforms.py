"""4x4 homogeneous transforms ``T_a_b`` (maps frame-b coordinates into frame a; metres)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def make_transform(R: np.ndarray | None = None, t: np.ndarray | None = None) -> np.ndarray:
    """``T`` (4, 4) from a rotation (3, 3) and a translation (3,)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = t
    return T


def yaw_transform(yaw: float, t: np.ndarray) -> np.ndarray:
    """Rotation by ``yaw`` radians about world z, then translation ``t``."""
    return make_transform(Rotation.from_euler("z", yaw).as_matrix(), t)


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply ``T`` (4, 4) to ``points`` (N, 3)."""
    return points @ T[:3, :3].T + T[:3, 3]


def mujoco_quat(R: np.ndarray) -> np.ndarray:
    """MuJoCo's (w, x, y, z) quaternion of a rotation matrix."""
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


def from_mujoco_pose(pos: np.ndarray, quat_wxyz: np.ndarray) -> np.ndarray:
    """``T`` (4, 4) from MuJoCo's position and (w, x, y, z) quaternion."""
    w, x, y, z = quat_wxyz
    return make_transform(Rotation.from_quat([x, y, z, w]).as_matrix(), pos)


def pose6(v) -> np.ndarray:
    """4 x 4 of ``(x, y, z, roll, pitch, yaw)`` (m, degrees, extrinsic xyz)."""
    return make_transform(Rotation.from_euler("xyz", v[3:], degrees=True).as_matrix(), v[:3])


def calibration_error(rng: np.random.Generator, metres: float, degrees: float) -> np.ndarray:
    """A frame's calibration error ``d`` (4, 4), in the frame itself: a translation uniform in
    ``±metres`` and a rotation of extrinsic x-y-z angles uniform in ``±degrees`` about its origin.
    A base calibrated as ``B`` is truly at ``B @ d``. The sim twin draws its arm's base so, and the
    floating wrist's training draws the same error about the same base (:mod:`gen2real.control.env`)."""
    t = rng.uniform(-metres, metres, 3)
    R = Rotation.from_euler("xyz", rng.uniform(-degrees, degrees, 3), degrees=True).as_matrix()
    return make_transform(R, t)
