"""Retarget one human hand trajectory to a robot hand: targets, solve (or copy), and checks."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import roma
import torch

from gen2real.config.schema import RetargetConfig
from gen2real.retarget.human import human_targets
from gen2real.retarget.optimizer import Retargeter, RetargetWeights
from gen2real.robot.config import RobotConfig
from gen2real.trajectory import HandTrajectory


@dataclass(frozen=True)
class RetargetOutput:
    """Arrays in the robot config's joint and actuator order (world frame, metres, radians)."""

    T_world_wrist: np.ndarray  # (T, 4, 4)
    joints: np.ndarray  # (T, J)
    actuators: np.ndarray  # (T, A)
    tips: np.ndarray  # (T, K, 3)
    tip_targets: np.ndarray  # (T, K, 3)
    tip_error: np.ndarray  # (T,) metres
    tip_names: tuple[str, ...]
    scale: float
    frames_tf: tuple[tuple[str, str], ...]
    T_parent_link: np.ndarray  # (T, F, 4, 4)
    metrics: dict[str, Any] = field(default_factory=dict)


def weights(cfg: RetargetConfig) -> RetargetWeights:
    return RetargetWeights(orientation=cfg.orientation_weight, joints=cfg.joint_weight, smooth=cfg.smooth_weight,
                           position=cfg.wrist_position_weight,
                           shape=cfg.shape_weight,
                           iterations=cfg.iterations, restarts=cfg.restarts, tolerance=cfg.tolerance,
                           wrist_floor=cfg.wrist_clearance_m)  # fmt: skip


def _link_frames(kin, joints: torch.Tensor, wrist_frame: str, link_frame) -> tuple[list, np.ndarray]:
    """(parent, child) frame names and parent-relative transforms (T, F, 4, 4) of every frame
    of the chain below its root (the root is the wrist)."""
    fk = {k: v.get_matrix() for k, v in kin.chain.forward_kinematics(joints).items()}
    root = kin.chain._root
    eye = torch.eye(4, dtype=joints.dtype).expand(len(joints), 4, 4)
    pairs, mats = [], []

    def walk(frame):
        T_p = eye if frame is root else fk[frame.name]
        for c in frame.children:
            pairs.append((wrist_frame if frame is root else link_frame(frame.name), link_frame(c.name)))
            mats.append(torch.linalg.solve(T_p, fk[c.name]))
            walk(c)

    walk(root)
    return pairs, torch.stack(mats, dim=1).numpy()


def _keypoint_metrics(kin, robot, full, R, x, ht) -> dict[str, Any]:
    """Mean distance (mm) of the robot's finger-shape keypoint frames from their human targets."""
    if not robot.keypoints or ht.keypoints is None:
        return {}
    fk = kin.chain.forward_kinematics(full)
    local = torch.stack([fk[f].get_matrix()[:, :3, 3] for f in robot.keypoints], dim=1)  # (T, M, 3)
    world = local @ R.transpose(-1, -2) + x[:, None]
    err = (world - ht.keypoints).norm(dim=-1)
    return {"keypoint_error_mm_mean": round(float(err.mean()) * 1e3, 3),
            "keypoint_error_mm_per_keypoint": {f: round(float(err[:, m].mean()) * 1e3, 3)
                                               for m, f in enumerate(robot.keypoints)}}  # fmt: skip


def retarget_hand(
    hand: HandTrajectory,
    robot: RobotConfig,
    cfg: RetargetConfig,
    kin=None,
    wrist_frame: str = "robot/wrist",
    link_frame=lambda name: f"robot/{name}",
) -> RetargetOutput:
    """Retarget a world-frame human ``hand`` (its wrist axis-angle and position, 45-D pose and 21
    MANO-order keypoints per frame) to ``robot`` by ``cfg.method``.

    Args:
        hand: the human hand trajectory, world frame (a record of one works too).
        robot: the robot hand's config; ``kin`` its built kinematics (built here if ``None``).
        cfg: method, weights and scale.
        wrist_frame, link_frame: the names the output's ``frames_tf`` gives the wrist and each link.
    """
    t0 = time.perf_counter()
    kin = kin or robot.build()
    ht = human_targets(hand, robot, kin, cfg.scale)
    T = len(ht.tips)
    if cfg.method == "copy":  # the paper's "No Retargeting": joint map and wrist, no optimization
        a = ht.joints.clamp(kin.lower, kin.upper)
        R, x = ht.wrist_R, ht.wrist_t
        tips = kin.compiled(a) @ R.transpose(-1, -2) + x[:, None]
        iterations = 0
    else:
        res = Retargeter(kin, weights(cfg), keypoint_frames=tuple(robot.keypoints))(
            ht.tips, ht.wrist_R, joint_targets=ht.joints, keypoints=ht.keypoints, wrist_t=ht.wrist_t
        )
        a, R, x, tips, iterations = res.actuated, res.wrist_R, res.wrist_t, res.tips, res.iterations
    solve_s = time.perf_counter() - t0
    full = kin.full_joints(a)  # (T, n) in chain order
    err = (tips - ht.tips).norm(dim=-1)  # (T, K)
    order = [kin.names.index(j) for j in robot.joints]
    T_w = torch.eye(4, dtype=kin.dtype).repeat(T, 1, 1)
    T_w[:, :3, :3], T_w[:, :3, 3] = R, x
    pairs, rel = _link_frames(kin, full, wrist_frame, link_frame)
    # checks: limits of all joints, couplings, and how far the wrist left the human's
    lo, hi = kin.joint_lower, kin.joint_upper
    limit_violation = float(torch.clamp(torch.maximum(lo - full, full - hi), min=0).max())
    coupling = float((full - (a @ kin.A.T + kin.b)).abs().max())
    ori_deg = torch.rad2deg(roma.rotmat_geodesic_distance(R, ht.wrist_R))
    per_frame = err.mean(-1)
    steps = (full[1:] - full[:-1]).abs().max(-1).values if T > 1 else torch.zeros(1, dtype=kin.dtype)
    metrics = {
        "method": cfg.method,
        "frames": T,
        "scale": round(ht.scale, 6),
        "tip_error_mm_mean": round(float(per_frame.mean()) * 1e3, 3),
        "tip_error_mm_p95": round(float(torch.quantile(per_frame, 0.95)) * 1e3, 3),
        "tip_error_mm_max": round(float(per_frame.max()) * 1e3, 3),
        "tip_error_mm_per_tip": {t: round(float(err[:, k].mean()) * 1e3, 3) for k, t in enumerate(kin.tips)},
        "tip_error_mm_per_frame": [round(float(e) * 1e3, 3) for e in per_frame],
        "wrist_rotation_deg_mean": round(float(ori_deg.mean()), 3),
        "wrist_position_mm_mean": round(float((x - ht.wrist_t).norm(dim=-1).mean()) * 1e3, 3),
        "wrist_height_m_min": round(float(x[:, 2].min()), 4),
        "wrist_frames_on_floor": int((x[:, 2] <= cfg.wrist_clearance_m + 1e-6).sum())
        if cfg.method == "optimize" and cfg.wrist_clearance_m is not None
        else 0,
        "joint_map_disagreement_rad_mean": round(float((a - ht.joints).abs().mean()), 4),
        "joint_limit_violation_rad_max": limit_violation,
        "coupling_violation_rad_max": coupling,
        "joint_step_rad_max": round(float(steps.max()), 4),
        **_keypoint_metrics(kin, robot, full, R, x, ht),
        "solver_iterations": iterations,
        "solve_ms_per_frame": round(solve_s * 1e3 / T, 4),
    }
    actuated_idx = [kin.actuated.index(j) for j in robot.actuated]
    return RetargetOutput(
        T_world_wrist=T_w.numpy(),
        joints=full[:, order].numpy(),
        actuators=a[:, actuated_idx].numpy(),
        tips=tips.numpy(),
        tip_targets=ht.tips.numpy(),
        tip_error=per_frame.numpy(),
        tip_names=tuple(kin.tips),
        scale=ht.scale,
        frames_tf=tuple(pairs),
        T_parent_link=rel,
        metrics=metrics,
    )
