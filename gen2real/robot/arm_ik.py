"""Differential inverse kinematics of the arm's flange, with mink, within joint limits.

One :meth:`ArmIK.step` is one servo period (the UR's 500 Hz): mink solves for the joint velocity
that best moves the flange toward its target under the joint position and velocity limits (a QP,
``daqp``), the change of velocity is clipped to the acceleration limit, and the result is
integrated over the period. A servo step aims ahead of a moving target by its last motion times
``1 / gain - 1`` (velocity feedforward: the step then lands on the target it was given, where a
proportional step alone stays ``v dt / gain`` behind a target moving at ``v``).
:meth:`ArmIK.reach` iterates steps to convergence (a pose the arm can hold), and
:func:`check_reachable` runs a whole wrist trajectory through it before any motion,
naming the first frame the arm cannot reach.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from gen2real.errors import Gen2RealError
from gen2real.robot import ur5e


class UnreachableError(Gen2RealError):
    """A wrist pose the arm cannot reach from its base within its limits."""


@dataclass
class Reached:
    """Where :meth:`ArmIK.reach` ended: joint angles, position error (m) and rotation error (rad)."""

    q: np.ndarray
    position_error: float
    rotation_error: float
    steps: int


def pose_error(T_now: np.ndarray, T_target: np.ndarray) -> tuple[float, float]:
    """Position (m) and rotation (rad) distance between two poses."""
    from scipy.spatial.transform import Rotation

    dp = float(np.linalg.norm(T_now[:3, 3] - T_target[:3, 3]))
    dr = float(Rotation.from_matrix(T_now[:3, :3].T @ T_target[:3, :3]).magnitude())
    return dp, dr


def _ahead(T: np.ndarray, T_last: np.ndarray, k: float) -> np.ndarray:
    """``T`` moved on by ``k`` times its motion from ``T_last`` (position, and rotation in the world frame)."""
    from scipy.spatial.transform import Rotation

    out = T.copy()
    out[:3, 3] = T[:3, 3] + k * (T[:3, 3] - T_last[:3, 3])
    turn = Rotation.from_matrix(T[:3, :3] @ T_last[:3, :3].T).as_rotvec()
    out[:3, :3] = Rotation.from_rotvec(k * turn).as_matrix() @ T[:3, :3]
    return out


class ArmIK:
    """Differential IK of ``site`` on the arm's joints of ``model`` (other joints, a hand's, are
    held where they are).

    Args:
        model: a MuJoCo model holding the arm (joint names ``<prefix><joint>``).
        limits: the joint limits to keep to.
        site: the flange site (the target frame).
        prefix: the arm's joint name prefix.
        dt: s, one servo period.
        servo_gain: the fraction of the pose error a servo step (``accelerate=True``) asks to close:
            under the acceleration limit a gain of 1 turns tracking into a bang-bang limit cycle of
            the joint velocities (seen as a jittering flange); a static solve uses 1.
    """

    def __init__(self, model: mujoco.MjModel, limits: ur5e.ArmLimits | None = None, site: str = "ur5e_flange_site",
                 prefix: str = "ur5e_", dt: float = 1.0 / ur5e.SERVO_HZ, servo_gain: float = 0.3):  # fmt: skip
        import mink

        self.mink = mink
        self.model = model
        self.limits = limits or ur5e.ArmLimits()
        self.dt = dt
        self.servo_gain = servo_gain
        self.site = site
        self.joint_names = [prefix + j for j in ur5e.JOINTS]
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in self.joint_names]
        if min(ids) < 0:
            missing = [n for n, i in zip(self.joint_names, ids, strict=True) if i < 0]
            raise ValueError(f"ArmIK: the model has no joint(s) {missing}")
        self.qpos_adr = np.array([model.jnt_qposadr[i] for i in ids])
        self.dof_adr = np.array([model.jnt_dofadr[i] for i in ids])
        self._held = np.setdiff1d(np.arange(model.nv), self.dof_adr)  # dofs that are not the arm's
        self.configuration = mink.Configuration(model)
        self.task = mink.FrameTask(site, "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-3)
        self.mink_limits = [
            mink.ConfigurationLimit(model),
            mink.VelocityLimit(model, dict(zip(self.joint_names, self.limits.velocity, strict=True))),
        ]
        self._v = np.zeros(model.nv)
        self._last_target: np.ndarray | None = None
        self._base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, prefix + ur5e.JOINTS[0] + "_link")

    def base_position(self) -> np.ndarray:
        """Where the arm's first joint sits in the world (its base)."""
        return self.configuration.data.xpos[self._base].copy()

    def flange(self, qpos: np.ndarray) -> np.ndarray:
        """``T`` of the site at the model's full ``qpos``."""
        self.configuration.update(qpos)
        return self.configuration.get_transform_frame_to_world(self.site, "site").as_matrix()

    def step(self, qpos: np.ndarray, T_target: np.ndarray, dt: float | None = None,
             accelerate: bool = True) -> np.ndarray:  # fmt: skip
        """The full ``qpos`` one period later, the arm moved toward ``T_target`` (world frame);
        ``accelerate=False`` drops the acceleration limit (a static reachability solve)."""
        mink = self.mink
        dt = self.dt if dt is None else dt
        self.configuration.update(np.asarray(qpos, dtype=float))
        T_target = np.asarray(T_target, dtype=float)
        aim = T_target
        if accelerate:
            if self._last_target is not None:
                aim = _ahead(T_target, self._last_target, 1.0 / self.servo_gain - 1.0)
            self._last_target = T_target.copy()
        self.task.set_target(mink.SE3.from_matrix(aim))
        self.task.gain = self.servo_gain if accelerate else 1.0
        v = mink.solve_ik(self.configuration, [self.task], dt, solver="daqp", damping=1e-6, limits=self.mink_limits)
        v[self._held] = 0.0  # only the arm moves
        if accelerate:
            dv_max = np.array(self.limits.acceleration) * dt
            dv = np.clip(v[self.dof_adr] - self._v[self.dof_adr], -dv_max, dv_max)
            v[self.dof_adr] = self._v[self.dof_adr] + dv
        self._v = v
        q = self.configuration.integrate(v, dt)
        q[self.qpos_adr] = np.clip(q[self.qpos_adr], -np.array(self.limits.position), np.array(self.limits.position))
        return q

    def reset(self) -> None:
        """Forget the last velocity and target (a new motion starts at rest)."""
        self._v = np.zeros(self.model.nv)
        self._last_target = None

    def reach(self, qpos: np.ndarray, T_target: np.ndarray, max_steps: int = 400, tol_m: float = 5e-4,
              tol_rad: float = 5e-3) -> Reached:  # fmt: skip
        """Steps of 10 ms from ``qpos``, within the position and velocity limits, until the site is
        within tolerance of ``T_target`` (or ``max_steps``, 4 s of motion, have passed)."""
        self.reset()
        q = np.array(qpos, dtype=float)
        dp = dr = float("inf")
        for k in range(max_steps):
            dp, dr = pose_error(self.flange(q), T_target)
            if dp < tol_m and dr < tol_rad:
                return Reached(q, dp, dr, k)
            q = self.step(q, T_target, dt=0.01, accelerate=False)
        dp, dr = pose_error(self.flange(q), T_target)
        return Reached(q, dp, dr, max_steps)


def check_reachable(ik: ArmIK, qpos0: np.ndarray, targets: np.ndarray, tol_m: float = 2e-3,
                    tol_rad: float = 0.02) -> np.ndarray:  # fmt: skip
    """Joint trajectories (N, nq) that put the flange on each of ``targets`` (N, 4, 4), each frame
    reached from the last; raises :class:`UnreachableError` naming the first frame out of reach
    (and how far it stayed), before anything moves."""
    targets = np.asarray(targets, dtype=float)
    if targets.ndim != 3 or targets.shape[1:] != (4, 4) or not np.all(np.isfinite(targets)):
        raise ValueError(f"check_reachable needs finite (N, 4, 4) poses, got shape {targets.shape}")
    out, q = [], np.array(qpos0, dtype=float)
    for i, T in enumerate(targets):
        r = ik.reach(q, T, tol_m=tol_m, tol_rad=tol_rad)
        if r.position_error > tol_m or r.rotation_error > tol_rad:
            dist = float(np.linalg.norm(T[:3, 3] - ik.base_position()))
            raise UnreachableError(
                f"frame {i} of {len(targets)} is out of the arm's reach: the flange stayed "
                f"{r.position_error * 1000:.1f} mm and {np.degrees(r.rotation_error):.1f} deg from it "
                f"(target {np.round(T[:3, 3], 3).tolist()} m, {dist:.3f} m from the arm's base, reach {ur5e.REACH} m); "
                "move the arm's base (rollout.base_T_world) or the object"
            )
        out.append(r.q)
        q = r.q
    return np.stack(out)
