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
