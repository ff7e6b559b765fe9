"""The UR5e arm: the project's own model, from Universal Robots' published DH parameters.

Kinematics (standard Denavit-Hartenberg, one row per joint, base to flange): ``d`` 0.1625, 0, 0,
0.1333, 0.0997, 0.0996 m; ``a`` 0, -0.425, -0.3922, 0, 0, 0 m; ``alpha`` pi/2, 0, 0, pi/2, -pi/2, 0.
Limits from the UR5e's technical specification: every joint +-360 deg and 180 deg/s; joint torques
150 N m (base, shoulder, elbow) and 28 N m (the three wrists); link masses from UR's published
dynamics (3.761, 8.058, 2.846, 1.37, 1.3, 0.365 kg). :func:`forward` is the DH chain in numpy;
:func:`arm_mjcf` writes the same chain as MuJoCo bodies (each body's frame is the DH frame whose
z axis is its joint's axis), ending in a ``flange`` body where the hand is mounted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
D = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
A = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
#: rad, each joint's range (+-360 deg)
JOINT_LIMIT = 2 * math.pi
#: rad/s, each joint's top speed (180 deg/s)
MAX_SPEED = (math.pi,) * 6
#: N m, each joint's rated torque
MAX_TORQUE = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
#: kg, each link's mass (link i moves with joint i)
LINK_MASS = (3.761, 8.058, 2.846, 1.37, 1.3, 0.365)
#: m, the arm's reach (the specification's 850 mm)
REACH = 0.85
#: the 500 Hz of the controller's servo loop
SERVO_HZ = 500.0


@dataclass(frozen=True)
class ArmLimits:
    """Per-joint limits the arm is driven within (the safety layer may only tighten them)."""

    position: tuple[float, ...] = (JOINT_LIMIT,) * 6
    velocity: tuple[float, ...] = MAX_SPEED
    acceleration: tuple[float, ...] = (15.0,) * 6  # rad/s^2: about the 800 deg/s^2 a UR program may ask
    torque: tuple[float, ...] = MAX_TORQUE


def dh(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """The standard DH transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` (4 x 4)."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct],
                     [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])  # fmt: skip


def forward(q: np.ndarray) -> np.ndarray:
    """``T_base_flange`` (4 x 4) at joint angles ``q`` (6,)."""
    q = np.asarray(q, dtype=float)
    if q.shape != (6,) or not np.all(np.isfinite(q)):
        raise ValueError(f"ur5e.forward needs 6 finite joint angles, got {q!r}")
    T = np.eye(4)
    for theta, d, a, alpha in zip(q, D, A, ALPHA, strict=True):
        T = T @ dh(theta, d, a, alpha)
    return T


def _quat_x(angle: float) -> str:
    return f"{math.cos(angle / 2):.12g} {math.sin(angle / 2):.12g} 0 0"


def _segment(a: np.ndarray, b: np.ndarray, radius: float, name: str, rgba: str) -> str:
    if np.linalg.norm(b - a) < 1e-6:
        at = f"{a[0]:.6g} {a[1]:.6g} {a[2]:.6g}"
        return f'<geom name="{name}" type="sphere" size="{radius}" pos="{at}" rgba="{rgba}"/>'
    return (f'<geom name="{name}" type="capsule" size="{radius}" fromto="{a[0]:.6g} {a[1]:.6g} {a[2]:.6g} '
            f'{b[0]:.6g} {b[1]:.6g} {b[2]:.6g}" rgba="{rgba}"/>')  # fmt: skip


def arm_mjcf(prefix: str = "ur5e_", limits: ArmLimits | None = None, hand: str = "") -> str:
    """The arm as MJCF bodies (to put in a ``<worldbody>`` under the arm's base), with ``hand``
    (MJCF of the hand's body, in the flange frame) inside the flange body. Joints are named
    ``<prefix><joint>``, the flange body ``<prefix>flange``; each link's capsule runs along its
    DH offsets, its mass is UR's and its inertia that of the capsule."""
    lim = limits or ArmLimits()
    out, close = [], []
    colours = ("0.7 0.72 0.75 1", "0.2 0.35 0.6 1")
    for i, name in enumerate(JOINTS):
        # the body of link i: at the fixed part of link i-1 (Tz(d) Tx(a) Rx(alpha)), its joint about its z
        if i == 0:
            pos, quat = "0 0 0", "1 0 0 0"
        else:
            pos, quat = f"{A[i - 1]:.6g} 0 {D[i - 1]:.6g}", _quat_x(ALPHA[i - 1])
        out.append(f'<body name="{prefix}{name}_link" pos="{pos}" quat="{quat}">')
        close.append("</body>")
        rng = lim.position[i]
        out.append(f'<joint name="{prefix}{name}" type="hinge" axis="0 0 1" range="{-rng:.6g} {rng:.6g}" '
                   f'limited="true" damping="2" armature="0.1"/>')  # fmt: skip
        # link i spans from its joint to the next joint: z by d_i (before the joint's rotation is
        # undone, in this frame), then x by a_i
        mid = np.array([0.0, 0.0, D[i]])
        end = mid + np.array([A[i], 0.0, 0.0])
        radius = 0.06 if i < 3 else 0.045
        out.append(_segment(np.zeros(3), mid, radius, f"{prefix}{name}_geom_d", colours[i % 2]))
        out.append(_segment(mid, end, radius * 0.85, f"{prefix}{name}_geom_a", colours[i % 2]))
        centre = 0.5 * end
        out.append(f'<inertial pos="{centre[0]:.6g} {centre[1]:.6g} {centre[2]:.6g}" mass="{LINK_MASS[i]}" '
                   f'diaginertia="{_inertia(LINK_MASS[i], radius, end)}"/>')  # fmt: skip
    out.append(f'<body name="{prefix}flange" pos="{A[5]:.6g} 0 {D[5]:.6g}" quat="{_quat_x(ALPHA[5])}">')
    out.append(f'<site name="{prefix}flange_site" size="0.005"/>')
    if hand:
        out.append(hand)
    out.append("</body>")
    return "\n".join(out + close[::-1])


def _inertia(mass: float, radius: float, span: np.ndarray) -> str:
    """A solid cylinder's principal inertia (about its centre) for a link of ``span``: at least a
    sphere's, so a short link is not degenerate."""
    length = float(np.linalg.norm(span))
    axial = 0.5 * mass * radius**2
    transverse = mass * (3 * radius**2 + length**2) / 12.0
    return f"{max(transverse, axial):.6g} {max(transverse, axial):.6g} {axial:.6g}"


def arm_only_model(limits: ArmLimits | None = None) -> str:
    """A whole MJCF of the arm alone on a fixed base at the origin (tests, the reachability check)."""
    return ("<mujoco model=\"ur5e\"><compiler angle=\"radian\"/><option timestep=\"0.002\"/>"
            f"<worldbody><body name=\"ur5e_base\">{arm_mjcf(limits=limits)}</body></worldbody></mujoco>")  # fmt: skip
