"""The grasping environment: a ``gymnasium.Env`` around :mod:`gen2real.control.model`.

**Action** (in [-1, 1] per dimension, :func:`action_size`): 6 wrist coordinates (position and
the three wrist hinge angles, in the wrist joints' frame) and the hand's A actuators
(``control.action_space: actuators``) or J joints (``joints``), A and J from the robot config
(the Inspire: 6 and 12; ``tri_right``: 4 and 9). By ``mode``:

* ``residual`` (the paper): ``target = anchor + scale ⊙ action``, the anchor being the
  retargeted trajectory at the step being commanded; scales ``control.residual_*``.
* ``absolute`` (the paper's "No Residual"): ``target`` = the action mapped onto the anchor's
  wrist workspace (its range over the trajectory, widened by 5 cm / 0.3 rad) and onto each
  hand joint's full range; the anchor is still observed, only no longer added.
* ``replay`` (the anchor-replay baseline): the action is ignored; ``target = anchor``.

Hand targets are clipped to the joint ranges. Targets go to position actuators (PD) and the
physics runs ``round(1 / (control_hz · timestep))`` steps per control step.

**Observation**, the paper's ``s_t`` in this order (:func:`observation_parts`): hand joint
positions and velocities (J + J), wrist pose (position + the first two columns of its rotation)
and velocity (linear, angular), object pose and velocity (same forms), each fingertip's normal
contact force on the object (K), the anchor at the commanded step (wrist pose, J joints) and
the object reference there (pose): ``3 J + K + 48`` numbers, J joints and K fingertips from the
robot config (the Inspire: 89). World frame; normalization is the trainer's (``VecNormalize``).

**Episode**: one trial from a random initial object pose (``control.x_range``, ``y_range``,
``yaw_range_deg``; anchor and object reference move with it) and a random wrist calibration error
(``control.randomize``: the hand lands off where the controller believes it, and the observation
and the wrist reward see the believed wrist, as on an arm), the demonstration's length plus
``hold_seconds``. ``info`` carries the step's errors and reward terms; the last step's
``info["is_success"]`` says whether the trial met the success criteria at every step
(:mod:`gen2real.control.success`). With ``terminate_on_failure`` a trial ends at its first
failing step.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, ClassVar, Literal

import gymnasium as gym
import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from gen2real.config.schema import ControlConfig, SceneConfig
from gen2real.control import reward as rw
from gen2real.control.model import PREFIX, GraspModel, build_grasp_model, hand_action_size
from gen2real.control.reference import Reference, planar_motion
from gen2real.control.success import step_errors
from gen2real.geometry.support import supported_offset
from gen2real.geometry.transforms import calibration_error, pose6
from gen2real.robot.config import RobotConfig
from gen2real.robot.render import WRIST_JOINTS
from gen2real.sim import ObjectBody

#: m, how far inside the hull of its support on the table a randomized centre of mass is kept (a strip
#: narrower than twice this is a line), and how near the table's top a collision vertex is part of that
#: support (GraspEnv._resting_com)
SUPPORT_MARGIN_M = 0.0025
SUPPORT_TOLERANCE_M = 0.0002

Mode = Literal["residual", "absolute", "replay"]


@dataclass(frozen=True)
class GraspTask:
    """Everything a worker process needs to build the environment (picklable)."""

    robot: RobotConfig
    obj: ObjectBody
    scene: SceneConfig
    T_world_object0: np.ndarray  # (4, 4) the object's resting pose (the Scene's)
    reference: Reference  # nominal, at the control rate
    closure: dict | None = None  # what grasp closure changed (gen2real.control.anchor), if it ran
    part: Any = None  # the strategy's PartRegion (object frame): trials count the fingertip contacts on it
    grasp_type: str | None = None  # the strategy's ("pinch": the grasp search tries pinches of the part)
    symmetry_axis: tuple[float, float, float] | None = None  # a body of revolution's axis (object frame)


def observation_parts(robot: RobotConfig) -> dict[str, int]:
    """The observation's parts, in order, and their sizes for ``robot`` (J joints, K fingertips)."""
    J, K = len(robot.joints), len(robot.fingertips)
    return {"joints": J, "joint_velocities": J, "wrist_position": 3, "wrist_rotation": 6, "wrist_velocity": 6,
            "object_position": 3, "object_rotation": 6, "object_velocity": 6, "fingertip_forces": K,
            "anchor_wrist_position": 3, "anchor_wrist_rotation": 6, "anchor_joints": J,
            "object_reference_position": 3, "object_reference_rotation": 6}  # fmt: skip


def observation_size(robot: RobotConfig) -> int:
    """``3 J + K + 48``: the length of the observation vector for ``robot``."""
    return sum(observation_parts(robot).values())


def action_size(robot: RobotConfig, cfg: ControlConfig) -> int:
    """``6 + A`` (``action_space: actuators``, A actuators) or ``6 + J`` (``joints``)."""
    return 6 + hand_action_size(robot, cfg)


def _rot6(R: np.ndarray) -> np.ndarray:
    return R[:, :2].T.reshape(-1)


def wrist_coordinates(base_R: np.ndarray, T_world_wrist: np.ndarray) -> np.ndarray:
    """(N, 6) wrist joint coordinates: position in the wrist frame's axes, hinge angles
    (intrinsic x-y-z) of the rotation relative to ``base_R``."""
    pos = T_world_wrist[:, :3, 3] @ base_R
    rel = np.einsum("ji,njk->nik", base_R, T_world_wrist[:, :3, :3])
    return np.concatenate([pos, Rotation.from_matrix(rel).as_euler("XYZ")], 1)


def wrist_pose(base_R: np.ndarray, coords: np.ndarray) -> np.ndarray:
    """(N, 4, 4) world wrist poses of wrist coordinates (N, 6): the inverse of
    :func:`wrist_coordinates`."""
    coords = np.atleast_2d(np.asarray(coords, dtype=np.float64))
    T = np.tile(np.eye(4), (len(coords), 1, 1))
    T[:, :3, 3] = coords[:, :3] @ base_R.T
    T[:, :3, :3] = np.einsum("ij,njk->nik", base_R, Rotation.from_euler("XYZ", coords[:, 3:]).as_matrix())
    return T


def _check_reference(robot: RobotConfig, ref: Reference) -> None:
    """The anchor must be in ``robot``'s joint and actuator order (a RobotTrajectory retargeted
    to another hand is the usual cause when it is not)."""
    J, A = len(robot.joints), len(robot.actuators)
    if ref.joints.shape[-1] != J or ref.actuated.shape[-1] != A:
        raise ValueError(
            f"the anchor has {ref.joints.shape[-1]} joints and {ref.actuated.shape[-1]} actuators per step, but robot "
            f"{robot.name} has {J} joints and {A} actuators: retarget to {robot.name} (retarget.robot={robot.name})"
        )


def hand_rate(lo: np.ndarray, hi: np.ndarray, stroke_s: float) -> np.ndarray:
    """Per actuator, the fastest its target moves (units/s): a full ``lo``..``hi`` stroke in
    ``stroke_s`` (0: unbounded)."""
    span = np.asarray(hi, dtype=float) - np.asarray(lo, dtype=float)
    return span / stroke_s if stroke_s > 0.0 else np.full_like(span, np.inf)


class GraspEnv(gym.Env):
    metadata: ClassVar[dict] = {"render_modes": []}
    #: the object's pose the policy sees gets ``control.randomize``'s sensor noise (off where a real
    #: sensor, the twin's tracker, reports it)
    object_noise: bool = True

    def __init__(self, task: GraspTask, cfg: ControlConfig, mode: Mode = "residual", seed: int | None = None):
        super().__init__()
        self.task, self.cfg, self.mode = task, cfg, mode
        ref = task.reference
        _check_reference(task.robot, ref)
        base_R = Rotation.from_matrix(ref.T_world_wrist[:, :3, :3]).mean().as_matrix()
        self.gm: GraspModel = build_grasp_model(task.robot, task.obj, task.scene, cfg, base_R)
        m = self.gm.model
        self.model, self.data = m, mujoco.MjData(m)
        self.n_sub = max(1, round(1.0 / (cfg.control_hz * cfg.timestep)))
        joints = task.robot.joints
        self._hand_act_idx = np.array([joints.index(j) for j in self.gm.hand_act_joints])  # into the J joints
        self._ctrl_lo = m.actuator_ctrlrange[self.gm.hand_act, 0].copy()
        self._ctrl_hi = m.actuator_ctrlrange[self.gm.hand_act, 1].copy()
        self._hand_step = hand_rate(self._ctrl_lo, self._ctrl_hi, cfg.hand_stroke_s) * m.opt.timestep  # per substep
        self._tip_index = {int(b): k for k, b in enumerate(self.gm.tip_bodies)}
        self.reference = self._with_kinematics(ref)
        coords = wrist_coordinates(base_R, self.reference.T_world_wrist)
        self._abs_center = 0.5 * (coords.min(0) + coords.max(0))
        self._abs_span = 0.5 * (coords.max(0) - coords.min(0)) + np.array([0.05] * 3 + [0.3] * 3)
        n_act = action_size(task.robot, cfg)
        assert n_act == 6 + len(self.gm.hand_act), "the model's hand actuators disagree with the robot config"
        self.action_space = gym.spaces.Box(-1.0, 1.0, (n_act,), np.float32)
        self._K = len(self.gm.tip_sites)
        n_obs = observation_size(task.robot)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n_obs,), np.float32)
        self._rng = np.random.default_rng(seed)
        self._t = 0
        self._ep: Reference = self.reference
        # the floating wrist's root (its joints' parent, in the world): a trial's calibration error moves it
        self._wrist_root = int(m.jnt_bodyid[m.joint(PREFIX + WRIST_JOINTS[0]).id])
        assert m.body_parentid[self._wrist_root] == 0, "the floating wrist's root must hang from the world"
        self._root_T0 = np.eye(4)
        self._root_T0[:3, :3] = Rotation.from_quat(m.body_quat[self._wrist_root], scalar_first=True).as_matrix()
        self._root_T0[:3, 3] = m.body_pos[self._wrist_root]
        self._calib = np.eye(4)  # world <- the controller's belief: where the hand is, for where it is believed
        self._nominal: dict[str, Any] | None = None  # the model's physics before any trial's draw
        self._support: tuple | None = None  # the object's collision meshes and the table (GraspEnv._resting_com)
        self._delay_sub = 0  # physics steps each command waits within its period (control.randomize)
        self._noise = np.random.default_rng(0)  # the observation noise's stream (reseeded per trial)
        self.physics: dict[str, Any] = {}  # the trial's draw, for its summary
        self.part = task.part
        self._contacts = [0, 0]  # the trial's fingertip-object contacts (per contact and step): all, on the part

    # -- set-up ---------------------------------------------------------------------------------
    def _pose_hand(self, T_wrist: np.ndarray, joints: np.ndarray) -> None:
        d = self.data
        d.qpos[self.gm.wrist_qpos] = wrist_coordinates(self.gm.base_R, T_wrist[None])[0]
        d.qpos[self.gm.hand_qpos] = joints

    def _with_kinematics(self, ref: Reference) -> Reference:
        """The anchor's fingertip and link positions, posing the model at every step."""
        m, d = self.model, self.data
        tips, links = [], []
        for k in range(ref.steps):
            self._pose_hand(ref.T_world_wrist[k], ref.joints[k])
            mujoco.mj_kinematics(m, d)
            tips.append(d.site_xpos[self.gm.tip_sites].copy())
            links.append(d.xpos[self.gm.link_bodies].copy())
        return replace(ref, tips=np.stack(tips), links=np.stack(links))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        c = self.cfg
        g = self._rng
        dx, dy = g.uniform(*c.x_range), g.uniform(*c.y_range)
        yaw = np.radians(g.uniform(*c.yaw_range_deg))
        if options and "motion" in options:  # an explicit trial (evaluation)
            dx, dy, yaw = options["motion"]
        T0 = self.task.T_world_object0
        G = planar_motion(T0[:3, 3], dx, dy, yaw)
        ep = self.reference.moved(G)
        self._ep, self._G = ep, G
        self._v_obj, self._v_wrist, self._v_joints = ep.velocities()  # of the moved poses
        self._anchor_coords = wrist_coordinates(self.gm.base_R, ep.T_world_wrist)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        To = G @ T0
        d.qpos[self.gm.object_qpos : self.gm.object_qpos + 3] = To[:3, 3]
        d.qpos[self.gm.object_qpos + 3 : self.gm.object_qpos + 7] = Rotation.from_matrix(To[:3, :3]).as_quat(
            scalar_first=True
        )
        self._draw_physics()
        self._start(ep)
        mujoco.mj_forward(m, d)
        self._t = 0
        self._ok = True
        self._worst = dict.fromkeys(("rotation_deg", "translation_m", "joint_position_m", "fingertip_position_m"), 0.0)
        self._sum = dict.fromkeys(self._worst, 0.0)
        self._steps = 0
        self._contacts = [0, 0]
        return self._obs(), {"motion": (float(dx), float(dy), float(yaw))}

    def _draw_physics(self) -> None:
        """The trial's physics (``control.randomize``), each from the nominal model: every contact's
        friction (all geoms scaled alike: MuJoCo takes the larger of two geoms' friction, so scaling
        the object's alone would only ever raise it), the object's mass and inertia and its centre of
        mass, each hand actuator's stiffness, the command delay, and a fresh seed for this trial's
        observation noise. The draws come after the object's pose on the trial's stream."""
        m, gm, r = self.model, self.gm, self.cfg.randomize
        if self._nominal is None or self._nominal["model"] is not m:
            b, act = gm.object_body, gm.hand_act
            self._nominal = {"model": m, "friction": m.geom_friction.copy(), "mass": float(m.body_mass[b]),
                             "inertia": m.body_inertia[b].copy(), "ipos": m.body_ipos[b].copy(),
                             "gain": m.actuator_gainprm[act, 0].copy(),
                             "bias": m.actuator_biasprm[act, 1].copy()}  # fmt: skip
        nom, g, b, act = self._nominal, self._rng, gm.object_body, gm.hand_act
        friction = g.uniform(*r.friction_scale)
        mass = g.uniform(*r.mass_scale)
        com = self._resting_com(g.uniform(-r.com_offset_m, r.com_offset_m, 3), nom["ipos"])
        gains = g.uniform(*r.hand_gain_scale, len(act))
        delay = g.uniform(*r.action_delay_s)
        m.geom_friction[:] = nom["friction"] * friction
        m.body_mass[b] = nom["mass"] * mass
        m.body_inertia[b] = nom["inertia"] * mass
        m.body_ipos[b] = nom["ipos"] + com
        m.actuator_gainprm[act, 0] = nom["gain"] * gains
        m.actuator_biasprm[act, 1] = nom["bias"] * gains
        if np.any(com):  # the inertial frame leaves the body's: the compiler's shortcut no longer holds
            m.body_sameframe[b], m.body_simple[b] = 0, 0
        changed = bool(mass != 1.0 or np.any(com))
        if changed or self._nominal.get("changed"):  # the solver's constants follow the inertia (mj_setConst)
            # on scratch data: mj_setConst poses its data at qpos0, and the trial's object pose is set already
            if self._nominal.get("scratch") is None:
                self._nominal["scratch"] = mujoco.MjData(m)
            mujoco.mj_setConst(m, self._nominal["scratch"])
        self._nominal["changed"] = changed
        self._delay_sub = min(self.n_sub - 1, round(delay / m.opt.timestep))
        self._noise = np.random.default_rng(g.integers(2**63))
        self.physics = {"friction_scale": float(friction), "mass_scale": float(mass),
                        "com_offset_m": [float(v) for v in com], "hand_gain_scale": [float(v) for v in gains],
                        "action_delay_s": self._delay_sub * float(m.opt.timestep)}  # fmt: skip

    def _resting_com(self, com: np.ndarray, ipos: np.ndarray) -> np.ndarray:
        """The drawn centre-of-mass offset ``com`` (object frame) kept where the object still rests
        where it is posed: the horizontal part (in the world) is shortened toward the nominal
        centre of mass until it lies :data:`SUPPORT_MARGIN_M` inside the hull of the object's
        support (its collision parts' vertices within :data:`SUPPORT_TOLERANCE_M` of the table's
        top; :func:`supported_offset`): a box on its face keeps it whole; a marker lying on its
        side, on a strip of support narrower than twice the margin, keeps only the part along it
        (1 mm across it rolled the marker up to 100 deg and 5 cm before any finger touched it:
        the simulator holds each convex part at one contact point, and a strip of a few
        millimetres is a line to it). Perception sees an object where it rests: a centre of mass that would
        roll it away is not one the real object has. The vertical part is kept, and all of it off
        the table."""
        m, d = self.model, self.data
        if self._support is None or self._support[0] is not m:  # of this model (the sim twin swaps in its own)
            collides = (m.geom_contype | m.geom_conaffinity) & (m.geom_type == mujoco.mjtGeom.mjGEOM_MESH)
            parts = [g for g in sorted(self.gm.object_geoms) if collides[g]]
            meshes = {g: m.mesh_vert[m.mesh_vertadr[k] : m.mesh_vertadr[k] + m.mesh_vertnum[k]].copy()
                      for g in parts for k in [m.geom_dataid[g]]}  # fmt: skip
            self._support = (m, meshes, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table"))
        _, meshes, table = self._support
        if not np.any(com) or table < 0 or not meshes:
            return com
        mujoco.mj_kinematics(m, d)
        v = np.concatenate([v @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g] for g, v in meshes.items()])
        top = d.geom_xpos[table][2] + m.geom_size[table][2]
        support = v[v[:, 2] < top + SUPPORT_TOLERANCE_M, :2]
        R = d.xmat[self.gm.object_body].reshape(3, 3)
        c_w = R @ com
        p0 = (d.xpos[self.gm.object_body] + R @ ipos)[:2]
        if len(support):  # resting on the table
            c_w[:2] = supported_offset(support, p0, c_w[:2], SUPPORT_MARGIN_M)
        return R.T @ c_w

    def _draw_calibration(self) -> None:
        """The trial's calibration error (``control.randomize``): the arm's base, calibrated at
        ``B = base_T_world``, is truly at ``B @ d`` (drawn as the sim twin draws its base,
        :func:`~gen2real.geometry.transforms.calibration_error`), so the hand lands at ``calib @ pose``,
        ``calib = B d B⁻¹``, for every pose its joints are commanded to: the floating wrist's root moves
        by ``calib``."""
        r = self.cfg.randomize
        B = pose6(r.base_T_world)  # drawn at every strength, none too: the trials' streams stay aligned
        C = B @ calibration_error(self._rng, r.base_error_m, r.base_error_deg) @ np.linalg.inv(B)
        if r.base_error_m == 0.0 and r.base_error_deg == 0.0:
            C = np.eye(4)  # exactly (B d B⁻¹ rounds)
        self._calib = C
        T = C @ self._root_T0
        m = self.model
        m.body_pos[self._wrist_root] = T[:3, 3]
        m.body_quat[self._wrist_root] = Rotation.from_matrix(T[:3, :3]).as_quat(scalar_first=True)

    def _start(self, ep: Reference) -> None:
        """Draw the trial's calibration error, pose the hand on the episode's first anchor frame
        (where the controller believes it) and hold it there (the floating wrist's joints are set; a
        robot arm's twin, :mod:`gen2real.rollout.twin`, solves for its joints instead)."""
        self._draw_calibration()
        self._pose_hand(ep.T_world_wrist[0], ep.joints[0])
        self.data.ctrl[self.gm.wrist_act] = self._anchor_coords[0]
        self.data.ctrl[self.gm.hand_act] = ep.joints[0][self._hand_act_idx]

    # -- stepping -------------------------------------------------------------------------------
    def _actuate(self, w: np.ndarray, h: np.ndarray) -> None:
        """One control period toward wrist coordinates ``w`` and hand targets ``h``, over the physics'
        substeps: the floating wrist's PD target ramps from the last period's to ``w``
        (``control.wrist_ramp``), and each hand actuator's target moves toward ``h`` at the hand's
        speed (``control.hand_stroke_s`` a full stroke)."""
        d, gm, c = self.data, self.gm, self.cfg
        if self._delay_sub:  # the command arrives late: the last one's targets hold until then
            mujoco.mj_step(self.model, d, nstep=self._delay_sub)
        n = self.n_sub - self._delay_sub
        if not c.wrist_ramp and c.hand_stroke_s <= 0.0:
            d.ctrl[gm.wrist_act] = w
            d.ctrl[gm.hand_act] = h
            mujoco.mj_step(self.model, d, nstep=n)
            return
        w0 = d.ctrl[gm.wrist_act].copy()
        rate = self._hand_step
        for i in range(1, n + 1):
            d.ctrl[gm.wrist_act] = w0 + (w - w0) * (i / n) if c.wrist_ramp else w
            now = d.ctrl[gm.hand_act]
            d.ctrl[gm.hand_act] = now + np.clip(h - now, -rate, rate)
            mujoco.mj_step(self.model, d)

    def targets(self, action: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Wrist coordinates (6,) and hand actuator targets for ``action`` at step ``k``."""
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        c = self.cfg
        anchor_w = self._anchor_coords[k]
        anchor_h = self._ep.joints[k][self._hand_act_idx]
        if self.mode == "replay":
            w, h = anchor_w, anchor_h
        elif self.mode == "residual":
            scale = np.array([c.residual_wrist_pos] * 3 + [c.residual_wrist_rot] * 3)
            w, h = anchor_w + scale * a[:6], anchor_h + c.residual_joints * a[6:]
        else:
            w = self._abs_center + self._abs_span * a[:6]
            h = self._ctrl_lo + (self._ctrl_hi - self._ctrl_lo) * (a[6:] + 1.0) / 2.0
        return w, np.clip(h, self._ctrl_lo, self._ctrl_hi)

    def step(self, action):
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action holds NaN or Inf: {action}")
        k = min(self._t + 1, self._ep.steps - 1)
        w, h = self.targets(action, k)
        self._actuate(w, h)
        d = self.data
        self._t = k
        if not np.all(np.isfinite(d.qpos)):  # the simulation blew up: a failed trial, not a crash
            return self._obs(finite=False), -1.0, True, False, {"is_success": False, "diverged": True}
        state = self.state()
        seen = self.believed(state)
        errs = step_errors(state["T_object"], self._ep.T_world_object[k], state["links"], self._ep.links[k],
                           state["tips"], self._ep.tips[k], self.task.symmetry_axis)  # fmt: skip
        passed = errs.passes(self.cfg.success)
        self._ok = self._ok and all(passed.values())
        if self.part is not None:
            pts = self.tip_contact_points(state["T_object"])
            self._contacts[0] += len(pts)
            self._contacts[1] += int(self.part.contains(pts).sum()) if len(pts) else 0
        self._steps += 1
        for key in self._worst:
            v = getattr(errs, key)
            self._worst[key] = max(self._worst[key], v)
            self._sum[key] += v
        rc = self.cfg.reward
        q_ref = self._ep.joints[k]
        T_obj, ep = state["T_object"], self._ep
        terms = {
            "object": rw.object_following(
                T_obj, ep.T_world_object[k], state["v_object"], self._v_obj[k], rc, self.task.symmetry_axis
            ),
            "wrist": rw.wrist_tracking(seen["T_wrist"], ep.T_world_wrist[k], seen["v_wrist"], self._v_wrist[k], rc),
            "finger": rw.finger_joints(state["q"], q_ref, state["qd"], self._v_joints[k], rc),
            "contact": rw.contact(state["tip_forces"], bool(ep.contact_expected[k]), rc),
        }
        r = rw.total(terms, rc)
        failed = not all(passed.values())
        terminated = bool(failed and self.cfg.terminate_on_failure)
        truncated = bool(k >= self._ep.steps - 1) and not terminated
        info: dict[str, Any] = {"errors": errs, "terms": terms, "passed": passed}
        if terminated or truncated:
            info["is_success"] = bool(self._ok and k >= self._ep.steps - 1)
            info["trial"] = self.trial_summary(completed=k >= self._ep.steps - 1)
        return self._obs(seen), float(r), terminated, truncated, info

    def trial_summary(self, completed: bool) -> dict[str, Any]:
        n = max(self._steps, 1)
        p = self.physics
        drawn = {}
        if p:
            drawn = {"friction_scale": p["friction_scale"], "mass_scale": p["mass_scale"],
                     "com_offset_m": float(np.linalg.norm(p["com_offset_m"])),
                     "hand_gain_scale": float(np.mean(p["hand_gain_scale"])),
                     "action_delay_s": p["action_delay_s"]}  # fmt: skip
        counted = {}
        if self.part is not None:
            touched, on = self._contacts
            counted = {"tip_contacts": touched, "tip_contacts_on_part": on,
                       "contact_on_part": on / touched if touched else float("nan")}  # fmt: skip
        return {"success": bool(self._ok and completed), "steps": self._steps, **counted,
                **{f"physics_{k}": v for k, v in drawn.items()},
                **{f"max_{k}": v for k, v in self._worst.items()},
                **{f"mean_{k}": v / n for k, v in self._sum.items()}}  # fmt: skip

    # -- state ----------------------------------------------------------------------------------
    def tip_forces(self) -> np.ndarray:
        """(K,) normal contact force (N) of each fingertip link on the object."""
        m, d = self.model, self.data
        out = np.zeros(self._K)
        f6 = np.zeros(6)
        obj = self.gm.object_geoms
        for i in range(d.ncon):
            c = d.contact[i]
            if c.geom1 in obj:
                other = c.geom2
            elif c.geom2 in obj:
                other = c.geom1
            else:
                continue
            k = self._tip_index.get(int(m.geom_bodyid[other]))
            if k is not None:
                mujoco.mj_contactForce(m, d, i, f6)
                out[k] += abs(f6[0])
        return out

    def tip_contact_points(self, T_object: np.ndarray) -> np.ndarray:
        """(N, 3) where the fingertip links touch the object now, in the object's frame."""
        m, d, obj = self.model, self.data, self.gm.object_geoms
        pts = []
        for i in range(d.ncon):
            c = d.contact[i]
            other = c.geom2 if c.geom1 in obj else c.geom1 if c.geom2 in obj else None
            if other is not None and int(m.geom_bodyid[other]) in self._tip_index:
                pts.append(c.pos)
        if not pts:
            return np.zeros((0, 3))
        P = np.asarray(pts)
        return (P - T_object[:3, 3]) @ T_object[:3, :3]

    def state(self) -> dict[str, np.ndarray]:
        m, d, gm = self.model, self.data, self.gm
        v = np.zeros(6)

        def pose(body):
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = d.xmat[body].reshape(3, 3), d.xpos[body]
            return T

        def vel(body):
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, v, 0)
            return np.concatenate([v[3:], v[:3]])  # linear, angular

        return {
            "q": d.qpos[gm.hand_qpos].copy(), "qd": d.qvel[gm.hand_dof].copy(),
            "T_wrist": pose(gm.wrist_body), "v_wrist": vel(gm.wrist_body),
            "T_object": pose(gm.object_body), "v_object": vel(gm.object_body),
            "tip_forces": self.tip_forces(), "tips": d.site_xpos[gm.tip_sites].copy(),
            "links": d.xpos[gm.link_bodies].copy(),
        }  # fmt: skip

    def believed(self, state: dict) -> dict:
        """``state`` as the controller sees it: the wrist where it believes the hand is (the trial's
        calibration error taken out); everything else as measured."""
        if np.array_equal(self._calib, np.eye(4)):
            return state
        s = dict(state)
        inv = np.linalg.inv(self._calib)
        s["T_wrist"] = inv @ s["T_wrist"]
        R = inv[:3, :3]
        s["v_wrist"] = np.concatenate([R @ s["v_wrist"][:3], R @ s["v_wrist"][3:]])
        return s

    def _noisy(self, s: dict) -> dict:
        """``s`` as the policy's sensors report it (``control.randomize.obs_*``): Gaussian noise on the
        object's pose, the hand's joints and the fingertip forces; the wrist (the arm's encoders) and
        the rewards see none."""
        r = self.cfg.randomize
        if not (r.obs_object_position_m or r.obs_object_rotation_deg or r.obs_joint_rad or r.obs_tip_force_n):
            return s
        g, s = self._noise, dict(s)
        if self.object_noise:
            T = s["T_object"].copy()
            T[:3, 3] += g.normal(0.0, r.obs_object_position_m, 3)
            dR = Rotation.from_rotvec(np.radians(g.normal(0.0, r.obs_object_rotation_deg, 3))).as_matrix()
            T[:3, :3] = dR @ T[:3, :3]
            s["T_object"] = T
        s["q"] = s["q"] + g.normal(0.0, r.obs_joint_rad, len(s["q"]))
        s["tip_forces"] = np.maximum(0.0, s["tip_forces"] + g.normal(0.0, r.obs_tip_force_n, len(s["tip_forces"])))
        return s

    def _obs(self, state: dict | None = None, finite: bool = True) -> np.ndarray:
        """The policy's observation of ``state`` (one :meth:`believed` already; default: the current)."""
        if not finite:
            return np.zeros(self.observation_space.shape, np.float32)
        s = self._noisy(state or self.believed(self.state()))
        k = min(self._t + 1, self._ep.steps - 1)
        Tw, To = self._ep.T_world_wrist[k], self._ep.T_world_object[k]
        parts = [s["q"], s["qd"], s["T_wrist"][:3, 3], _rot6(s["T_wrist"][:3, :3]), s["v_wrist"],
                 s["T_object"][:3, 3], _rot6(s["T_object"][:3, :3]), s["v_object"], s["tip_forces"],
                 Tw[:3, 3], _rot6(Tw[:3, :3]), self._ep.joints[k], To[:3, 3], _rot6(To[:3, :3])]  # fmt: skip
        return np.concatenate(parts).astype(np.float32)
