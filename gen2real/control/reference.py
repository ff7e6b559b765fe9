"""The references an episode tracks, at the control rate: the anchor (the retargeted robot
trajectory) and the object reference (the demonstration's object trajectory).

Both are resampled from the demonstration's frames (positions and joints linearly, rotations by
slerp); ``hold_seconds`` more steps hold the last frame. A trial's random initial object pose
is a rigid motion ``G`` (a planar offset and a yaw about the object's vertical axis), applied
to the object reference and to the anchor alike (:meth:`Reference.moved`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


def _resample_poses(times: np.ndarray, T: np.ndarray, t: np.ndarray) -> np.ndarray:
    out = np.repeat(np.eye(4)[None], len(t), axis=0)
    tc = np.clip(t, times[0], times[-1])
    out[:, :3, :3] = Slerp(times, Rotation.from_matrix(T[:, :3, :3]))(tc).as_matrix()
    for k in range(3):
        out[:, k, 3] = np.interp(tc, times, T[:, k, 3])
    return out


def _resample(times: np.ndarray, x: np.ndarray, t: np.ndarray) -> np.ndarray:
    tc = np.clip(t, times[0], times[-1])
    flat = x.reshape(len(times), -1)
    return np.stack([np.interp(tc, times, flat[:, k]) for k in range(flat.shape[1])], 1).reshape(len(t), *x.shape[1:])


@dataclass(frozen=True)
class Reference:
    """Per control step: anchor wrist pose, all hand joints (robot config order), the actuated
    joints, and the object reference pose; plus the anchor's fingertip and link positions
    (filled by the environment from its model) and whether contact is expected."""

    dt: float
    T_world_wrist: np.ndarray  # (N, 4, 4)
    joints: np.ndarray  # (N, J) the robot config's joints
    actuated: np.ndarray  # (N, A) its actuators' joints
    T_world_object: np.ndarray  # (N, 4, 4)
    contact_expected: np.ndarray  # (N,) bool
    tips: np.ndarray | None = None  # (N, K, 3)
    links: np.ndarray | None = None  # (N, L, 3)

    @property
    def steps(self) -> int:
        return len(self.T_world_wrist)

    @classmethod
    def from_demo(cls, times, T_world_wrist, joints, actuated, T_world_object, control_hz: float,
                  hold_seconds: float, lift_threshold: float = 0.005, contact_lead: float = 0.5,
                  slide_threshold: float = 0.02):  # fmt: skip
        """Resample a demonstration. Contact is expected from ``contact_lead`` seconds before
        the object reference first rises ``lift_threshold`` metres above where it started, or
        slides ``slide_threshold`` sideways (larger: a generated video's object drifts about
        1.5 cm over a clip without being touched)."""
        times = np.asarray(times, dtype=np.float64)
        dt = 1.0 / control_hz
        n = int(np.floor((times[-1] - times[0] + hold_seconds) / dt)) + 1
        t = times[0] + dt * np.arange(n)
        obj = _resample_poses(times, np.asarray(T_world_object), t)
        d = obj[:, :3, 3] - obj[0, :3, 3]
        moved = (d[:, 2] > lift_threshold) | (np.linalg.norm(d[:, :2], axis=-1) > slide_threshold)
        t_lift = t[np.argmax(moved)] if moved.any() else np.inf
        return cls(
            dt=dt,
            T_world_wrist=_resample_poses(times, np.asarray(T_world_wrist), t),
            joints=_resample(times, np.asarray(joints), t),
            actuated=_resample(times, np.asarray(actuated), t),
            T_world_object=obj,
            contact_expected=t >= t_lift - contact_lead,
        )

    def moved(self, G: np.ndarray) -> Reference:
        """The reference under the rigid motion ``G`` (4x4, world)."""

        def pts(x):
            return None if x is None else x @ G[:3, :3].T + G[:3, 3]

        return replace(self, T_world_wrist=G @ self.T_world_wrist, T_world_object=G @ self.T_world_object,
                       tips=pts(self.tips), links=pts(self.links))  # fmt: skip

    def velocities(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Finite-difference (N, 6) object and wrist velocities (linear, angular; world) and
        (N, J) joint velocities of the reference."""

        def twist(T):
            v = np.gradient(T[:, :3, 3], self.dt, axis=0)
            rel = Rotation.from_matrix(T[1:, :3, :3]) * Rotation.from_matrix(T[:-1, :3, :3]).inv()
            w = rel.as_rotvec() / self.dt
            w = np.concatenate([w, w[-1:]]) if len(w) else np.zeros((1, 3))
            return np.concatenate([v, w], 1)

        return twist(self.T_world_object), twist(self.T_world_wrist), np.gradient(self.joints, self.dt, axis=0)


def planar_motion(center: np.ndarray, dx: float, dy: float, yaw: float) -> np.ndarray:
    """A yaw ``yaw`` (rad) about the vertical axis through ``center``, then an offset (dx, dy)."""
    G = np.eye(4)
    G[:3, :3] = Rotation.from_euler("z", yaw).as_matrix()
    c = np.asarray(center, dtype=np.float64)
    G[:3, 3] = c - G[:3, :3] @ c + np.array([dx, dy, 0.0])
    return G
