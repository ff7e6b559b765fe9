"""Small synthetic grasping tasks for tests and benchmarks (no artifacts needed): a box on the
table with the hand hovering above it or pushing it (:func:`box_task`), and a can beside an
open hand that the reference lifts (:func:`can_task`)."""

from __future__ import annotations

import numpy as np
import trimesh

from gen2real.config import load_config
from gen2real.control.env import GraspTask
from gen2real.control.reference import Reference
from gen2real.robot.config import RobotConfig
from gen2real.sim import ObjectBody


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _wrist_rotation(robot: RobotConfig, R_human: np.ndarray) -> np.ndarray:
    """The robot's wrist rotation for a human wrist rotation (the config's wrist convention)."""
    return R_human @ np.asarray(robot.human_wrist_axes_in_robot, dtype=np.float64).T


def box_task(control, seconds: float = 2.0, amplitude: float = 0.03, hz: float = 1.0, kind: str = "hover",
             robot: str | RobotConfig = "inspire_right") -> GraspTask:  # fmt: skip
    """``hover``: the hand moves sinusoidally (``amplitude`` m at ``hz``) high above a resting
    box, every actuator opening and closing between 10 % and 50 % of its range; the box's
    reference is to stay put. Any hand (``robot``: a config name or the config). ``push``: palm
    down, fingers toward the box, the anchor wrist advances 3 cm while the box's reference
    slides 4 cm: replaying the anchor pushes the box short of its reference, and a residual can
    make up the difference (wrist positions sized for the Inspire's 0.21 m reach)."""
    box = trimesh.creation.box((0.06, 0.06, 0.06))
    obj = ObjectBody((box.vertices, box.faces), ((box.vertices, box.faces),), 0.1)
    robot = robot if isinstance(robot, RobotConfig) else RobotConfig.load(robot)
    t = np.arange(0.0, seconds + 1e-9, 1.0 / 15.0)
    T0 = np.eye(4)
    T0[2, 3] = 0.03
    wrist = np.repeat(np.eye(4)[None], len(t), axis=0)
    obj_ref = np.repeat(T0[None], len(t), axis=0)
    n_act = len(robot.actuators)
    if kind == "push":
        s = _smoothstep((t / seconds - 0.25) / 0.75)
        wrist[:, :3, :3] = _wrist_rotation(robot, np.eye(3))  # the human frame: fingers +x, palm down
        wrist[:, 0, 3] = -0.26 + 0.03 * s
        wrist[:, 2, 3] = 0.055
        obj_ref[:, 0, 3] = 0.04 * s
        act = np.zeros((len(t), n_act))
    else:
        # high above the box so nothing touches: fingers along -x, thumb up, the palm facing -y
        R_human = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
        wrist[:, :3, :3] = _wrist_rotation(robot, R_human)
        wrist[:, 0, 3] = -0.12 + amplitude * np.sin(2 * np.pi * hz * t)
        wrist[:, 2, 3] = 0.25
        kin = robot.build()
        lo, hi = kin.lower.numpy(), kin.upper.numpy()
        act = lo + (hi - lo) * (0.3 + 0.2 * np.sin(2 * np.pi * hz * t))[:, None]
    joints = robot.full_joints(act)
    # no drift in this synthetic reference: any slide is the push
    ref = Reference.from_demo(
        t, wrist, joints, act, obj_ref, control.control_hz, control.hold_seconds, slide_threshold=0.005
    )
    return GraspTask(robot=robot, obj=obj, scene=load_config("quick").scene, T_world_object0=T0, reference=ref)


def can_task(control, seconds: float = 2.5, radius: float = 0.033, height: float = 0.10, mass: float = 0.3,
             gap: float = 0.02, raise_wrist: float = 0.0) -> GraspTask:  # fmt: skip
    """A can (cylinder) on the table, the open hand beside it, palm toward it ``gap`` away and
    fingers across it; from 1.3 s the object reference and the anchor wrist rise 10 cm in 1 s
    while the anchor's fingers stay open: an anchor that goes through the motion without
    grasping, as a retargeted one can (replayed, the can stays on the table). ``raise_wrist``
    moves the hand up along the can (across the fingers), toward its top rim."""
    robot = RobotConfig.load("inspire_right")
    t = np.arange(0.0, seconds + 1e-9, 1.0 / 15.0)
    cyl = trimesh.creation.cylinder(radius=radius, height=height, sections=32)
    obj = ObjectBody((cyl.vertices, cyl.faces), ((cyl.vertices, cyl.faces),), mass)
    T0 = np.eye(4)
    T0[2, 3] = height / 2
    lift = 0.10 * _smoothstep((t - 1.3) / 1.0)
    obj_ref = np.repeat(T0[None], len(t), axis=0)
    obj_ref[:, 2, 3] += lift
    # wrist frame: palm normal +x, fingers +z; palm centre (0, 0.003, 0.072), finger bases z = 0.137
    W = np.eye(4)
    W[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # palm +x, fingers +y
    W[:3, 3] = (-(radius + 0.013 + gap), -0.147, height / 2 + 0.003 + raise_wrist)
    wrist = np.repeat(W[None], len(t), axis=0)
    wrist[:, 2, 3] += lift
    act = np.zeros((len(t), 6))
    act[:, 0], act[:, 1] = 1.0, 0.1  # thumb turned across the palm, fingers straight
    ref = Reference.from_demo(t, wrist, robot.full_joints(act), act, obj_ref, control.control_hz, control.hold_seconds)
    return GraspTask(robot=robot, obj=obj, scene=load_config("quick").scene, T_world_object0=T0, reference=ref)
