"""The synthetic demonstrator's motion: approach → pre-shape → close → lift.

All in the world frame. The object rests until the hand has closed, then follows the
wrist rigidly. Phases are fractions of the clip's duration. The hand and the object are the
library's trajectory types (:mod:`gen2real.trajectory`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from gen2real.demo.grasp import Grasp
from gen2real.trajectory import HandTrajectory, ObjectTrajectory


@dataclass(frozen=True, eq=False)
class DemoMotion:
    """The demonstration over T frames: the ``hand`` and the ``object`` (world frame, the hand's
    keypoints its own motion's), ``grasped`` (T,) bool (the object follows the hand) and
    ``phase`` (T,) int (0 approach, 1 pre-shape, 2 close, 3 lift)."""

    hand: HandTrajectory
    object: ObjectTrajectory
    grasped: np.ndarray
    phase: np.ndarray

    def __post_init__(self) -> None:
        n = self.hand.frames
        if self.object.frames != n or np.shape(self.grasped) != (n,) or np.shape(self.phase) != (n,):
            raise ValueError(f"a demonstration's hand, object, grasped and phase must all have {n} frames")
        if self.hand.frame != "world" or self.object.frame != "world" or self.hand.fps != self.object.fps:
            raise ValueError("a demonstration's hand and object are world-frame trajectories at one frame rate")

    @property
    def times(self) -> np.ndarray:
        """(T,) s."""
        return self.hand.times


def _smooth(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def demo_motion(
    grasp: Grasp,
    T_world_object: np.ndarray,
    duration: float,
    fps: float,
    phases: tuple[float, float, float] = (0.35, 0.5, 0.7),
    approach_distance: float = 0.12,
    lift_height: float = 0.10,
    open_pose: np.ndarray | None = None,
) -> DemoMotion:
    """Build the motion of one demonstration from a grasp (object frame) and the object pose."""
    n = max(2, round(duration * fps))
    t = np.arange(n) / fps
    s = t / t[-1]
    a_end, p_end, c_end = phases
    R_obj = T_world_object[:3, :3]
    R_grasp = R_obj @ Rotation.from_rotvec(grasp.global_orient).as_matrix()
    p_grasp = R_obj @ grasp.transl + T_world_object[:3, 3]
    approach_w = R_obj @ np.asarray(grasp.strategy.approach)
    p_start = p_grasp - approach_w * approach_distance + np.array([0.0, 0.0, 0.04])
    R_start = Rotation.from_matrix(R_grasp) * Rotation.from_rotvec([0.0, 0.0, 0.0])
    open_pose = np.zeros(45) if open_pose is None else open_pose
    pre_pose = open_pose + 0.5 * (grasp.pose - open_pose)

    transl = np.zeros((n, 3))
    pose = np.zeros((n, 45))
    phase = np.zeros(n, dtype=int)
    for i, si in enumerate(s):
        if si <= a_end:  # approach with an open hand
            u = _smooth(si / a_end)
            transl[i] = p_start + u * (p_grasp - p_start)
            pose[i] = open_pose
            phase[i] = 0
        elif si <= p_end:  # pre-shape at the grasp
            u = _smooth((si - a_end) / (p_end - a_end))
            transl[i] = p_grasp
            pose[i] = open_pose + u * (pre_pose - open_pose)
            phase[i] = 1
        elif si <= c_end:  # close
            u = _smooth((si - p_end) / (c_end - p_end))
            transl[i] = p_grasp
            pose[i] = pre_pose + u * (grasp.pose - pre_pose)
            phase[i] = 2
        else:  # lift
            u = _smooth((si - c_end) / (1.0 - c_end))
            transl[i] = p_grasp + np.array([0.0, 0.0, lift_height * u])
            pose[i] = grasp.pose
            phase[i] = 3
    rots = Slerp([0.0, 1.0], Rotation.concatenate([R_start, Rotation.from_matrix(R_grasp)]))(np.ones(n))
    grasped = phase == 3
    T_obj = np.repeat(T_world_object[None], n, axis=0)
    T_hand_grasp = np.eye(4)
    T_hand_grasp[:3, :3], T_hand_grasp[:3, 3] = R_grasp, p_grasp
    rel = np.linalg.inv(T_hand_grasp) @ T_world_object  # object in the hand frame at closure
    for i in np.flatnonzero(grasped):
        Th = np.eye(4)
        Th[:3, :3], Th[:3, 3] = rots[i].as_matrix(), transl[i]
        T_obj[i] = Th @ rel
    hand = HandTrajectory.from_motion(rots.as_rotvec(), transl, pose, fps=fps, frame="world")
    return DemoMotion(hand, ObjectTrajectory(T_obj, fps, "world"), grasped, phase)
