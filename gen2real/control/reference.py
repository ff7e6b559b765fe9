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


def rest_based(times, T_ref, T_rest, lift_threshold: float, join_seconds: float) -> np.ndarray:
    """The object reference ``T_ref`` (T, 4, 4, at ``times``) made to start where the simulated
    object rests, ``T_rest``, and to stay there until the demonstration lifts it.

    A parsed reference starts a centimetre or two from the resting pose (the parse's first frame is
    set onto the table by :func:`~gen2real.scene.stage.settle_on_table`), and an untouched object's
    reference wanders while the hand occludes it (a cup's by 4 cm in x before the grasp). Neither is
    motion: an object nobody touches does not move. So:

    1. every frame is moved by the first frame's offset to the rest pose, in the object's frame
       (``T_ref(k) T_ref(0)⁻¹ T_rest`` would turn the lift about the world's origin; ``T_ref(k) X``,
       ``X = T_ref(0)⁻¹ T_rest``, keeps it about the object);
    2. the lift's onset ``k_on`` is the last frame at table height (within ``lift_threshold`` of the
       rest height) before the reference's highest frame; up to it the reference is ``T_rest``;
    3. from ``k_on`` the height follows the moved parse, and the horizontal position and the rotation
       join it from the rest pose over ``join_seconds`` (a smoothstep), so that the drift the parse
       had at the onset does not appear as a jump.

    A reference that never rises ``lift_threshold`` is only moved (1): there is no onset to hold to."""
    times = np.asarray(times, dtype=np.float64)
    T_ref = np.asarray(T_ref, dtype=np.float64)
    T_rest = np.asarray(T_rest, dtype=np.float64)
    X = np.linalg.inv(T_ref[0]) @ T_rest
    T1 = T_ref @ X
    z = T1[:, 2, 3] - T_rest[2, 3]
    top = int(np.argmax(z))
    if z[top] <= lift_threshold:
        return T1
    k_on = int(np.flatnonzero(z[: top + 1] <= lift_threshold)[-1])
    out = np.repeat(T_rest[None], len(T1), axis=0)
    s = np.clip((times - times[k_on]) / join_seconds, 0.0, 1.0) if join_seconds > 0 else (times >= times[k_on]) * 1.0
    w = s * s * (3.0 - 2.0 * s)
    R_rest = Rotation.from_matrix(T_rest[:3, :3])
    for k in range(k_on, len(T1)):
        rel = (Rotation.from_matrix(T1[k, :3, :3]) * R_rest.inv()).as_rotvec()  # world frame, from the rest pose
        out[k, :3, :3] = (Rotation.from_rotvec(w[k] * rel) * R_rest).as_matrix()
        out[k, :2, 3] = (1.0 - w[k]) * T_rest[:2, 3] + w[k] * T1[k, :2, 3]
        out[k, 2, 3] = T1[k, 2, 3]
    return out


def planar_motion(center: np.ndarray, dx: float, dy: float, yaw: float) -> np.ndarray:
    """A yaw ``yaw`` (rad) about the vertical axis through ``center``, then an offset (dx, dy)."""
    G = np.eye(4)
    G[:3, :3] = Rotation.from_euler("z", yaw).as_matrix()
    c = np.asarray(center, dtype=np.float64)
    G[:3, 3] = c - G[:3, :3] @ c + np.array([dx, dy, 0.0])
    return G
