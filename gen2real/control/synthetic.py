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


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def box_task(control, seconds: float = 2.0, amplitude: float = 0.03, hz: float = 1.0, kind: str = "hover") -> GraspTask:
    """``hover``: the hand moves sinusoidally (``amplitude`` m at ``hz``) high above a resting
    box, fingers opening and closing; the box's reference is to stay put. ``push``: palm down,
    fingers toward the box, the anchor wrist advances 3 cm while the box's reference slides
    4 cm: replaying the anchor pushes the box short of its reference, and a residual can make
    up the difference."""
    box = trimesh.creation.box((0.06, 0.06, 0.06))
    obj = ObjectBody((box.vertices, box.faces), ((box.vertices, box.faces),), 0.1)
    robot = RobotConfig.load("inspire_right")
    t = np.arange(0.0, seconds + 1e-9, 1.0 / 15.0)
    T0 = np.eye(4)
    T0[2, 3] = 0.03
    wrist = np.repeat(np.eye(4)[None], len(t), axis=0)
    obj_ref = np.repeat(T0[None], len(t), axis=0)
    if kind == "push":
        s = _smoothstep((t / seconds - 0.25) / 0.75)
        wrist[:, :3, :3] = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # fingers +x, palm down
        wrist[:, 0, 3] = -0.26 + 0.03 * s
        wrist[:, 2, 3] = 0.055
        obj_ref[:, 0, 3] = 0.04 * s
        act = np.zeros((len(t), 6))
    else:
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
    # no drift in this synthetic reference: any slide is the push
    ref = Reference.from_demo(t, wrist, joints, act, obj_ref, control.control_hz, control.hold_seconds,
                              slide_threshold=0.005)
    return GraspTask(robot=robot, obj=obj, scene=load_config("quick").scene, T_world_object0=T0, reference=ref)
