"""The paper's reward, ``r = λo r_O + λw r_w + λq r_q + λc r_C``, one small function per term.

Each tracking term is ``exp(-Σ k_i e_i)`` over its errors, so it lies in (0, 1] and is 1 on the
reference; the weights λ and the scales k are ``control.reward`` in the config.
"""

from __future__ import annotations

import numpy as np

from gen2real.config.schema import RewardConfig


def rotation_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Geodesic angle (rad) between two rotation matrices."""
    c = (np.trace(Ra @ Rb.T) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def object_following(T_obj, T_ref, vel, vel_ref, cfg: RewardConfig, axis=None) -> float:
    """r_O: the object's pose ``T_obj ⊖ T_ref`` (position metres, rotation radians) and its
    velocity (6-D, linear then angular) against the object reference; ``axis`` (object frame), a
    body of revolution's: its spin about it does not count."""
    from gen2real.objects.symmetry import axis_angle

    e_p = float(np.linalg.norm(T_obj[:3, 3] - T_ref[:3, 3]))
    Ra, Rb = T_obj[:3, :3], T_ref[:3, :3]
    e_r = rotation_angle(Ra, Rb) if axis is None else axis_angle(Ra, Rb, np.asarray(axis))
    e_v = float(np.linalg.norm(np.asarray(vel) - np.asarray(vel_ref)))
    return float(np.exp(-cfg.object_pos_scale * e_p - cfg.object_rot_scale * e_r - cfg.object_vel_scale * e_v))


def wrist_tracking(T_wrist, T_ref, vel, vel_ref, cfg: RewardConfig) -> float:
    """r_w: the wrist's pose and velocity against the anchor's."""
    e_p = float(np.linalg.norm(T_wrist[:3, 3] - T_ref[:3, 3]))
    e_r = rotation_angle(T_wrist[:3, :3], T_ref[:3, :3])
    e_v = float(np.linalg.norm(np.asarray(vel) - np.asarray(vel_ref)))
    return float(np.exp(-cfg.wrist_pos_scale * e_p - cfg.wrist_rot_scale * e_r - cfg.wrist_vel_scale * e_v))


def finger_joints(q, q_ref, qd, qd_ref, cfg: RewardConfig) -> float:
    """r_q: mean absolute joint position (rad) and velocity (rad/s) error against the anchor."""
    e_q = float(np.mean(np.abs(np.asarray(q) - np.asarray(q_ref))))
    e_v = float(np.mean(np.abs(np.asarray(qd) - np.asarray(qd_ref))))
    return float(np.exp(-cfg.joint_scale * e_q - cfg.joint_vel_scale * e_v))


def contact(tip_forces, expected: bool, cfg: RewardConfig) -> float:
    """r_C: the fraction of fingertips pressing on the object (normal force above the
    threshold), while the reference expects contact; 0 otherwise."""
    if not expected:
        return 0.0
    f = np.asarray(tip_forces)
    return float(np.mean(f > cfg.contact_force_threshold))


def total(terms: dict[str, float], cfg: RewardConfig) -> float:
    return (cfg.object_weight * terms["object"] + cfg.wrist_weight * terms["wrist"]
            + cfg.finger_weight * terms["finger"] + cfg.contact_weight * terms["contact"])  # fmt: skip
