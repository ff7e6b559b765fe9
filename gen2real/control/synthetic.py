"""A small synthetic grasping task for tests and benchmarks: a box on the table, the robot
hand hovering above it on a sinusoidal anchor (which its PD lags), the object reference at
rest. Needs no artifacts."""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from gen2real.config import load_config
from gen2real.control.env import GraspTask
from gen2real.control.reference import Reference
from gen2real.robot.config import RobotConfig
from gen2real.sim import ObjectBody


def box_task(control, seconds: float = 2.0, amplitude: float = 0.03, hz: float = 1.0) -> GraspTask:
    box = trimesh.creation.box((0.06, 0.06, 0.06))
    obj = ObjectBody((box.vertices, box.faces), ((box.vertices, box.faces),), 0.1)
    robot = RobotConfig.load("inspire_right")
    t = np.arange(0.0, seconds + 1e-9, 1.0 / 15.0)
    T0 = np.eye(4)
    T0[2, 3] = 0.03
    wrist = np.repeat(np.eye(4)[None], len(t), axis=0)
    # palm down, fingers along +x, high above the box so nothing touches
    wrist[:, :3, :3] = Rotation.from_euler("xyz", [90, 0, -90], degrees=True).as_matrix()
    wrist[:, 0, 3] = -0.12 + amplitude * np.sin(2 * np.pi * hz * t)
    wrist[:, 2, 3] = 0.25
    act = 0.4 + 0.3 * np.sin(2 * np.pi * hz * t)[:, None] * np.ones(6)
    act[:, 1] *= 0.5  # thumb pitch range is 0.6
    joints = np.zeros((len(t), 12))
    name = robot.joints
    for i, j in enumerate(robot.actuated):
        joints[:, name.index(j)] = act[:, i]
    for c in robot.couplings:
        joints[:, name.index(c.follower)] = c.multiplier * joints[:, name.index(c.source)] + c.offset
    ref = Reference.from_demo(t, wrist, joints, act, np.repeat(T0[None], len(t), axis=0), control.control_hz,
                              control.hold_seconds)  # fmt: skip
    return GraspTask(robot=robot, obj=obj, scene=load_config("quick").scene, T_world_object0=T0, reference=ref)
