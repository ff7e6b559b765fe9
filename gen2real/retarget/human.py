"""From a human hand trajectory to the retargeting targets of one robot hand.

* **Fingertips:** the human keypoints named by the robot config's ``fingertips`` map, scaled
  about the human wrist by the human→robot hand ``scale``. ``scale: auto`` is the ratio of the
  two hands' wrist-to-middle-fingertip chain lengths (sums of bone lengths, so the pose does
  not change it); ``1.0`` keeps the human's contact points where they are, on the object,
  and leaves the size difference to the free wrist position.
* **Finger-shape keypoints** (if the config names any): the human joints they map to, scaled
  the same way.
* **Wrist rotation:** the human wrist frame (x along the middle finger, y toward the thumb,
  z out of the back of the hand) mapped into the robot's wrist convention:
  ``R_robot = R_human @ Cᵀ``, with ``C`` the config's ``human_wrist_axes_in_robot``.
* **Joint targets:** the config's ``joint_map``: each robot actuated joint is ``scale ×`` the
  sum of an anatomical component (flexion, abduction or twist, from
  :class:`~gen2real.hand.limits.JointLimits`) of its human joints, plus ``offset``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import roma
import torch

from gen2real.hand.limits import JointLimits
from gen2real.hand.topology import JOINT_NAMES, KEYPOINT_NAMES, PARENTS
from gen2real.robot.config import RobotConfig
from gen2real.robot.kinematics import HandKinematics
from gen2real.trajectory import HandTrajectory

_COMPONENT = {"twist": 0, "flexion": 1, "abduction": 2}


@dataclass(frozen=True)
class HumanTargets:
    tips: torch.Tensor  # (T, K, 3) world, scaled, in the robot's fingertip order
    tips_unscaled: torch.Tensor  # (T, K, 3) the human fingertips themselves
    wrist_R: torch.Tensor  # (T, 3, 3) robot-convention wrist rotation
    wrist_t: torch.Tensor  # (T, 3) the human wrist position
    joints: torch.Tensor  # (T, n_actuated) joint-map targets (not clipped)
    scale: float
    keypoints: torch.Tensor | None = None  # (T, M, 3) finger-shape keypoints, scaled like the tips


def human_chain_length(keypoints: np.ndarray, tip: str = "middle_tip") -> float:
    """Median over frames of the bone-length sum from the wrist to ``tip`` (metres)."""
    from gen2real.hand.topology import TIP_NAMES, TIP_PARENTS

    j = TIP_PARENTS[TIP_NAMES.index(tip)]
    chain = [KEYPOINT_NAMES.index(tip)]
    while j >= 0:
        chain.append(j)
        j = PARENTS[j]
    kp = np.asarray(keypoints)[:, chain]
    return float(np.median(np.linalg.norm(np.diff(kp, axis=1), axis=-1).sum(-1)))


def robot_chain_length(kin: HandKinematics, tip: str) -> float:
    """The robot's wrist-to-``tip`` chain length at zero joints (metres)."""
    return float(kin.compiled.chain_lengths()[kin.tips.index(tip)])


def human_targets(hand: HandTrajectory, robot: RobotConfig, kin: HandKinematics,
                  scale: float | str = 1.0) -> HumanTargets:  # fmt: skip
    """Targets for ``kin`` from a world-frame human ``hand`` (its wrist, pose and MANO-order
    keypoints, every frame: retargeting does not mask invalid frames, which hold the last valid
    estimate); ``scale``: a factor, or ``"auto"`` (see the module docstring)."""
    if hand.frame != "world":
        raise ValueError(f"retargeting needs a world-frame hand trajectory, got one in the {hand.frame} frame")
    dt = kin.dtype
    global_orient, transl, pose, keypoints = hand.global_orient, hand.transl, hand.pose, hand.keypoints
    kp = torch.as_tensor(keypoints, dtype=dt)
    wrist = torch.as_tensor(transl, dtype=dt)
    if scale == "auto":
        human_tip = "middle_tip"
        robot_tip = next((s for s, h in robot.fingertips.items() if h == human_tip), None)
        if robot_tip is None:
            raise ValueError("scale: auto needs a robot fingertip mapped to the human middle_tip")
        s = robot_chain_length(kin, robot_tip) / human_chain_length(keypoints, human_tip)
    else:
        s = float(scale)
    idx = [KEYPOINT_NAMES.index(robot.fingertips[t]) for t in kin.tips]
    raw = kp[:, idx]
    tips = wrist[:, None] + s * (raw - wrist[:, None])
    C = torch.as_tensor(robot.human_wrist_axes_in_robot, dtype=dt)
    R_h = roma.rotvec_to_rotmat(torch.as_tensor(global_orient, dtype=dt))
    local = JointLimits(dtype=dt).to_local(torch.as_tensor(pose, dtype=dt))  # (T, 15, 3)
    joints = torch.zeros(len(kp), len(kin.actuated), dtype=dt)
    by_robot = {e.robot: e for e in robot.joint_map}
    mid = (kin.lower + kin.upper) / 2
    for i, name in enumerate(kin.actuated):
        e = by_robot.get(name)
        if e is None:  # unmapped: mid-range
            joints[:, i] = mid[i]
            continue
        total = sum(local[:, JOINT_NAMES.index(h) - 1, _COMPONENT[e.component]] for h in e.human)
        joints[:, i] = e.scale * total + e.offset
    kps = None
    if robot.keypoints:
        kidx = [KEYPOINT_NAMES.index(h) for h in robot.keypoints.values()]
        kps = wrist[:, None] + s * (kp[:, kidx] - wrist[:, None])
    return HumanTargets(tips, raw, R_h @ C.T, wrist, joints, s, kps)
