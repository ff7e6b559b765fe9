"""The sim twin: a UR5e (the project's DH model, :mod:`gen2real.robot.ur5e`) with the hand on its
flange, and the scene's table and object, in MuJoCo; the policy trained on the floating wrist
runs on it closed loop.

:class:`TwinEnv` is the grasping environment (:class:`~gen2real.control.env.GraspEnv`: the same
observation, reward, anchor and success criteria) with the floating wrist replaced by the arm.
Each policy step's wrist target becomes a flange target (through the mount and the base
calibration). At the servo's 500 Hz the flange's path between two policy targets is, by
``rollout.wrist``, the policy's target through a first-order lag (:class:`FlangePath`;
``compliant``, the default, where the hand hangs from the flange on a mount that applies the
training's wrist PD law, :class:`MountLaw`) or a linear / slerp interpolation from the last target
(``interpolate``, a rigid mount). Differential IK (:class:`~gen2real.robot.arm_ik.ArmIK`: mink on the arm alone,
joint position, velocity and acceleration limits) gives the joints, the safety layer checks them
and sends them to the arm backend, and the physics advances one 2 ms step. The hand gets its 6 actuator commands once
per policy step, as ANGLE_SET register values through the robot config's calibration (a policy of
the 12 simulated joints drives the 6 actuated ones; the couplings move the rest, as on the real
hand).

Per trial the arm's base is displaced within its calibration tolerance: the controller plans with
the nominal base, the world has the displaced one, and the policy sees the wrist where the
controller believes it is. Before any motion the whole (moved) demonstration is checked for
reachability; a frame out of reach fails the trial by name (the nominal demonstration out of reach
fails the rollout, :class:`~gen2real.robot.arm_ik.UnreachableError`).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from gen2real.config.schema import ControlConfig, RolloutConfig
from gen2real.control.env import GraspEnv, GraspTask, hand_rate, wrist_pose
from gen2real.control.model import PREFIX, GraspModel
from gen2real.geometry.transforms import calibration_error, mujoco_quat, pose6
from gen2real.robot import ur5e
from gen2real.robot.arm_ik import ArmIK, UnreachableError, check_reachable
from gen2real.robot.config import HandHardware, HandRegister, RobotConfig
from gen2real.robot.render import WRIST_JOINTS
from gen2real.rollout.interfaces import ArmState, HandState
from gen2real.rollout.safety import SafetyLayer, SafetyStop
from gen2real.scene.stage import camera_pose, object_bounds
from gen2real.sim.render import OPTICAL_TO_MUJOCO
from gen2real.sim.scene_model import OBJECT_BODY, build_table_scene

ARM_PREFIX = "ur5e_"
#: N m/rad and N m s/rad of the twin's joint servo (the UR's own stiff joint control): position
#: feedback, and velocity feedback around the command's own velocity (feedforward), so a moving
#: command is tracked without the lag a plain PD has
ARM_KP = (20000.0, 20000.0, 15000.0, 4000.0, 4000.0, 2500.0)
ARM_KV = tuple(0.01 * k for k in ARM_KP)


def hand_hardware(robot: RobotConfig, model: mujoco.MjModel | None = None, prefix: str = "") -> HandHardware:
    """The robot config's register calibration, or one made of the actuators' ranges (a hand
    with no driver: register 1000 at the range's low end, 0 at its high end); ``model`` holds the
    hand's actuators named ``prefix + name`` (default: the hand's own MJCF)."""
    if robot.hardware is not None:
        return robot.hardware
    m = model or mujoco.MjModel.from_xml_path(str(robot.model_path))
    dofs = []
    for act in robot.actuators:
        lo, hi = m.actuator(prefix + act).ctrlrange
        dofs.append(HandRegister(actuator=act, q_open=float(lo), q_closed=float(hi)))
    return HandHardware(dofs=dofs)


@dataclass(frozen=True)
class TwinModel:
    """The compiled twin and the indices its backends use."""

    grasp: GraspModel  # wrist_* hold the arm's qpos / dof / actuator indices
    arm_base_body: int
    arm_velocity_act: np.ndarray  # (6,) the velocity-feedback actuators (ctrl: the command's joint velocity)
    T_flange_wrist: np.ndarray
    base_T_world: np.ndarray  # nominal
    T_world_camera: np.ndarray  # the scene's camera (optical frame), the tracker's and the log's
    hand_calibration: HandHardware
    register_act: np.ndarray  # (6,) twin actuator id of each register dof
    register_levers: np.ndarray  # (6,) m, each register dof's lever arm at its fingertip (load -> FORCE_ACT)


def build_twin(robot: RobotConfig, task: GraspTask, control: ControlConfig, rollout: RolloutConfig,
               base_R: np.ndarray, floating: GraspModel) -> TwinModel:  # fmt: skip
    """Compile the twin: the table scene, the arm at ``rollout.base_T_world`` and ``robot``'s hand
    on the flange at ``rollout.mount``. ``rollout.wrist``: ``compliant`` keeps the hand's six wrist
    joints between flange and hand, driven by :class:`MountLaw` with the training's wrist law (the
    compliance an admittance controller on the flange's force-torque sensor gives the arm);
    ``interpolate`` removes them (a rigid mount)."""
    robot.check_simulation()
    period = 1.0 / ur5e.SERVO_HZ
    T_world_camera = camera_pose(task.scene, object_bounds(task.obj.parts, task.T_world_object0))
    T_cam_mj = T_world_camera.copy()
    T_cam_mj[:3, :3] = T_world_camera[:3, :3] @ OPTICAL_TO_MUJOCO
    spec = build_table_scene(task.obj, task.scene.model_copy(update={"timestep": period}), T_cam_mj)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.noslip_iterations = control.noslip_iterations
    B = pose6(rollout.base_T_world)
    mount = pose6(rollout.mount)
    arm = mujoco.MjSpec.from_string(
        f'<mujoco><compiler angle="radian"/><option timestep="{period}"/><worldbody><body name="base">'
        f"{ur5e.arm_mjcf(prefix='')}</body></worldbody></mujoco>"
    )
    frame = spec.worldbody.add_frame()
    frame.pos = B[:3, 3].tolist()
    frame.quat = mujoco_quat(B[:3, :3]).tolist()
    spec.attach(arm, prefix=ARM_PREFIX, frame=frame)
    hand = mujoco.MjSpec.from_file(str(robot.model_path))
    hand.option.timestep = period
    for i, name in enumerate(WRIST_JOINTS):
        if rollout.wrist == "compliant":  # the floating wrist's joints become the mount's (MountLaw drives them)
            j = hand.joint(name)
            j.stiffness = [0.0, 0.0, 0.0]
            kv = control.wrist_kv_pos if i < 3 else control.wrist_kv_rot
            j.damping = [kv, 0.0, 0.0]  # integrated implicitly; MountLaw gives it back
        else:
            hand.delete(hand.joint(name))
    flange = spec.body(f"{ARM_PREFIX}flange")
    mframe = flange.add_frame()
    mframe.pos = mount[:3, 3].tolist()
    mframe.quat = mujoco_quat(mount[:3, :3]).tolist()
    spec.attach(hand, prefix=PREFIX, frame=mframe)
    for body in spec.bodies:
        if body.name.startswith((PREFIX, ARM_PREFIX)):
            body.gravcomp = 1.0  # the UR compensates gravity, its payload setting the hand's
    for g in spec.geoms:
        if g.name.startswith(ARM_PREFIX):  # the links are drawn; their contacts are the UR's own business
            g.contype, g.conaffinity = 0, 0
    for kind in ("servo", "velocity"):  # position feedback, then velocity feedback with the command's feedforward
        for i, j in enumerate(ur5e.JOINTS):
            act = spec.add_actuator(name=f"{ARM_PREFIX}{j}_{kind}", target=f"{ARM_PREFIX}{j}",
                                    trntype=mujoco.mjtTrn.mjTRN_JOINT)  # fmt: skip
            if kind == "servo":
                act.set_to_position(kp=ARM_KP[i], kv=0.0)
            else:
                act.set_to_velocity(kv=ARM_KV[i])
            act.forcerange = [-ur5e.MAX_TORQUE[i], ur5e.MAX_TORQUE[i]]
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Attach conflict")
        m = spec.compile()

    def jq(name):
        return int(m.joint(name).qposadr[0])

    def jd(name):
        return int(m.joint(name).dofadr[0])

    arm_joints = [ARM_PREFIX + j for j in ur5e.JOINTS]
    hand_act = np.array([m.actuator(PREFIX + a).id for a in robot.actuators])
    obj_body = m.body(OBJECT_BODY).id
    obj_joint = m.body_jntadr[obj_body]
    tips = np.array([m.site(PREFIX + s).id for s in robot.fingertips])
    jointed = [b for b in range(m.nbody) if m.body(b).name.startswith(PREFIX) and m.body_jntnum[b] > 0
               and m.body(b).name != PREFIX + robot.wrist_body]  # fmt: skip
    names = [m.body(b).name for b in jointed]
    floating_names = [floating.model.body(b).name for b in floating.link_bodies]
    if names != floating_names:
        raise RuntimeError(f"the twin's hand links {names} differ from the floating hand's {floating_names}")
    grasp = GraspModel(
        model=m, base_R=np.asarray(base_R, dtype=float),
        wrist_qpos=np.array([jq(n) for n in arm_joints]), wrist_dof=np.array([jd(n) for n in arm_joints]),
        hand_qpos=np.array([jq(PREFIX + j) for j in robot.joints]),
        hand_dof=np.array([jd(PREFIX + j) for j in robot.joints]),
        wrist_act=np.array([m.actuator(f"{ARM_PREFIX}{j}_servo").id for j in ur5e.JOINTS]),
        hand_act=hand_act, hand_act_joints=tuple(robot.actuated),
        object_qpos=int(m.jnt_qposadr[obj_joint]), object_dof=int(m.jnt_dofadr[obj_joint]), object_body=int(obj_body),
        wrist_body=int(m.body(PREFIX + robot.wrist_body).id), tip_sites=tips,
        tip_bodies=np.array([m.site_bodyid[s] for s in tips]), link_bodies=np.array(jointed),
        object_geoms=frozenset(g for g in range(m.ngeom) if m.geom_bodyid[g] == obj_body),
    )  # fmt: skip
    cal = hand_hardware(robot, m, PREFIX)
    register_act = np.array([m.actuator(PREFIX + d.actuator).id for d in cal.dofs])
    levers = actuator_levers(m, robot, PREFIX)
    register_levers = np.array([levers[d.actuator] for d in cal.dofs])
    return TwinModel(grasp=grasp, arm_base_body=int(m.body(f"{ARM_PREFIX}base").id),
                     arm_velocity_act=np.array([m.actuator(f"{ARM_PREFIX}{j}_velocity").id for j in ur5e.JOINTS]),
                     T_flange_wrist=mount, base_T_world=B, T_world_camera=T_world_camera, hand_calibration=cal,
                     register_act=register_act,
                     register_levers=register_levers)  # fmt: skip


def actuator_levers(m: mujoco.MjModel, robot: RobotConfig, prefix: str = "", at: float = 0.5) -> dict[str, float]:
    """Each actuator's lever arm at its fingertip, m: how far the farthest fingertip downstream of
    its joint moves per radian of the actuator (its couplings' followers moving with it), with every
    actuator at ``at`` of its range. A fingertip force ``F`` loads the actuator with ``F * lever``."""
    d = mujoco.MjData(m)
    tips = np.array([m.site(prefix + s).id for s in robot.fingertips])
    follow = robot.couplings_by_source()

    def place(qs: dict[str, float]) -> np.ndarray:
        for joint, q in qs.items():
            d.qpos[m.joint(prefix + joint).qposadr[0]] = q
            for follower, k, c in follow.get(joint, []):
                d.qpos[m.joint(prefix + follower).qposadr[0]] = k * q + c
        mujoco.mj_kinematics(m, d)
        return d.site_xpos[tips].copy()

    mid = {}
    for act, joint in robot.actuators.items():
        lo, hi = m.actuator(prefix + act).ctrlrange
        mid[joint] = float(lo + at * (hi - lo))
    base = place(mid)
    out, h = {}, 1e-5
    for act, joint in robot.actuators.items():
        moved = place({**mid, joint: mid[joint] + h})  # every actuator is set again on each call
        ks = _tips_of(m, prefix + joint, tips)
        out[act] = float(max(np.linalg.norm(moved[k] - base[k]) for k in ks) / h) if ks else float("nan")
    return out


def _tips_of(m: mujoco.MjModel, joint: str, tips: np.ndarray) -> tuple[int, ...]:
    """The fingertip sites (indices into ``tips``) downstream of ``joint``'s body."""
    body = int(m.jnt_bodyid[m.joint(joint).id])
    out = []
    for k, s in enumerate(tips):
        b = int(m.site_bodyid[s])
        while b > 0 and b != body:
            b = int(m.body_parentid[b])
        if b == body:
            out.append(k)
    return tuple(out)


# -- the twin's backends ---------------------------------------------------------------------------
class SimArm:
    """The twin's arm: servo commands become its joint servos' targets; a joint whose servo
    saturates its rated torque for ``collision_cycles`` cycles raises a protective stop (what the
    UR's collision detection does)."""

    name = "sim-twin UR5e"

    def __init__(self, env: TwinEnv, collision_cycles: int = 25):
        self.env = env
        self.address = "mujoco (sim twin)"
        self.collision_cycles = collision_cycles
        self._saturated = 0
        self.protective_stop = False
        self.emergency_stop = False
        self.stopped = False
        self.commands = 0

    def _q(self) -> np.ndarray:
        return self.env.data.qpos[self.env.gm.wrist_qpos].copy()

    def state(self) -> ArmState:
        d, gm = self.env.data, self.env.gm
        q = self._q()
        mode = 7 if self.emergency_stop else (3 if self.protective_stop else 1)
        return ArmState(q=q, qd=d.qvel[gm.wrist_dof].copy(), T_base_tcp=None,  # the layer reads the flags only
                        protective_stop=self.protective_stop, emergency_stop=self.emergency_stop, safety_mode=mode,
                        timestamp=float(d.time))  # fmt: skip

    def servo_j(self, q: np.ndarray) -> None:
        if self.stopped:
            raise RuntimeError("the arm was stopped: servoing needs a new start")
        d, gm, tw = self.env.data, self.env.gm, self.env.twin
        q = np.asarray(q, dtype=float)
        d.ctrl[tw.arm_velocity_act] = (q - d.ctrl[gm.wrist_act]) / self.env.period
        d.ctrl[gm.wrist_act] = q
        self.commands += 1

    def move_j(self, q: np.ndarray, speed: float = 1.0) -> None:
        """The twin puts the arm at rest at ``q`` (a rollout's start)."""
        d, gm = self.env.data, self.env.gm
        d.qpos[gm.wrist_qpos] = q
        d.qvel[gm.wrist_dof] = 0.0
        d.ctrl[gm.wrist_act] = q
        d.ctrl[self.env.twin.arm_velocity_act] = 0.0
        self.stopped = False

    def servo_stop(self) -> None:
        """Hold where the arm is (decelerating in one cycle)."""
        d, gm = self.env.data, self.env.gm
        d.ctrl[gm.wrist_act] = d.qpos[gm.wrist_qpos]
        d.ctrl[self.env.twin.arm_velocity_act] = 0.0
        self.stopped = True

    def stop_l(self) -> None:
        self.servo_stop()

    def after_step(self) -> None:
        """Read the joint servos' torques after a physics step (the collision check)."""
        d, gm = self.env.data, self.env.gm
        tau = np.abs(d.actuator_force[gm.wrist_act] + d.actuator_force[self.env.twin.arm_velocity_act])
        if np.any(tau >= 0.999 * np.array(ur5e.MAX_TORQUE)):
            self._saturated += 1
            if self._saturated >= self.collision_cycles:
                self.protective_stop = True
        else:
            self._saturated = 0

    def close(self) -> None:
        pass


class SimHand:
    """The twin's hand, behind the same registers as the real one: ANGLE_SET becomes each
    actuator's target, moved toward it at SPEED_SET's rate (a full stroke in
    ``control.hand_stroke_s`` at SPEED_SET 1000, as in training); ANGLE_ACT reads the joints back; FORCE_ACT is
    what the RH56's sensor in each linear actuator reads: the actuator's load as the force at its
    fingertip (load / lever arm, :func:`actuator_levers`, in the calibration's N per unit); ERROR
    is what a test injects."""

    name = "sim-twin hand"

    def __init__(self, env: TwinEnv):
        self.env = env
        self.address = "mujoco (sim twin)"
        tw = env.twin
        self.cal = tw.hand_calibration
        self.target = np.zeros(len(self.cal.dofs))
        self.speed = np.full(len(self.cal.dofs), 1000)
        self.force_set = np.full(len(self.cal.dofs), 1000)
        n = len(self.cal.dofs)
        self.error = np.zeros(n, dtype=int)
        self.commands = 0
        m = env.model
        self._lo = m.actuator_ctrlrange[tw.register_act, 0].copy()
        self._hi = m.actuator_ctrlrange[tw.register_act, 1].copy()
        self.joint_qpos = np.array([m.jnt_qposadr[m.actuator_trnid[a, 0]] for a in tw.register_act])
        self._closing = np.sign([d.q_closed - d.q_open for d in self.cal.dofs])
        self._unit = self.cal.force_units()
        self._rate = hand_rate(self._lo, self._hi, env.cfg.hand_stroke_s)  # at SPEED_SET 1000

    def angles_rad(self, reg: np.ndarray) -> np.ndarray:
        return np.array([d.to_angle(r) for d, r in zip(self.cal.dofs, reg, strict=True)], dtype=float)

    def registers(self, q: np.ndarray) -> np.ndarray:
        return np.array([int(d.to_register(x)) for d, x in zip(self.cal.dofs, q, strict=True)])

    def set_angles(self, angles: np.ndarray) -> None:
        self.target = self.angles_rad(np.asarray(angles))
        self.commands += 1

    def set_forces(self, forces: np.ndarray) -> None:
        self.force_set = np.asarray(forces, dtype=int)

    def set_speeds(self, speeds: np.ndarray) -> None:
        self.speed = np.clip(np.asarray(speeds, dtype=int), 1, 1000)

    def place(self, q: np.ndarray) -> None:
        """Put the actuators' targets at ``q`` (rad, register order) at once (a rollout's start)."""
        self.target = np.asarray(q, dtype=float).copy()
        self.env.data.ctrl[self.env.twin.register_act] = self.target

    def advance(self, dt: float) -> None:
        """One servo period: each actuator's target moves toward ANGLE_SET at SPEED_SET's rate; a
        finger whose FORCE_ACT has reached FORCE_SET stops closing, its command held where it is
        (the RH56's firmware stops the motor; the lead screw holds the grip)."""
        d = self.env.data
        ids = self.env.twin.register_act
        rate = self._rate * (self.speed / 1000.0)
        now = d.ctrl[ids]
        step = np.clip(self.target - now, -rate * dt, rate * dt)
        held = (self._closing * step > 0) & (self._force() >= self.force_set)
        step[held] = 0.0
        d.ctrl[ids] = now + step

    def _force(self) -> np.ndarray:
        """Each dof's FORCE_ACT (units): its actuator's load as fingertip force."""
        load = np.abs(self.env.data.actuator_force[self.env.twin.register_act])
        return load / (self.env.twin.register_levers * self._unit)

    def read(self) -> HandState:
        d = self.env.data
        q = d.qpos[self.joint_qpos]
        zeros = np.zeros(len(self.cal.dofs), dtype=int)
        return HandState(angle=self.registers(q), force=np.rint(self._force()).astype(int), error=self.error.copy(),
                         status=zeros, temperature=zeros.copy())  # fmt: skip

    def close(self) -> None:
        pass


# -- the flange's path ----------------------------------------------------------------------------
def wrist_gains(cfg: ControlConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The training's wrist PD per coordinate (3 positions, 3 hinge angles): kp, kv and the force limit."""
    kp = np.array([cfg.wrist_kp_pos] * 3 + [cfg.wrist_kp_rot] * 3)
    kv = np.array([cfg.wrist_kv_pos] * 3 + [cfg.wrist_kv_rot] * 3)
    return kp, kv, np.array([cfg.wrist_force] * 3 + [cfg.wrist_torque] * 3)


class MountLaw:
    """The compliant mount's law (``rollout.wrist=compliant``): the hand on the flange feels the
    training's wrist PD exactly, ``kp (u - x) - kv x'`` in the floating wrist's six coordinates (position
    along ``base_R``'s axes, the intrinsic x-y-z hinge angles), clipped at ``control.wrist_force`` and
    ``wrist_torque`` per coordinate, ``u`` the wrist target of this servo cycle (ramped as in training).

    The hand hangs from the flange on six joints of the same kinds (three slides, then three hinges
    about the same centre), so the training's law is carried over as its wrench (a force through the
    hinges' centre, a torque) and set as the mount joints' generalized forces. Springs on the hand's
    deviation from the flange instead agree with the training only near the wrist frame's own
    orientation: measured on the mug's residual policy with an exact base, 6/10 and 8/10 twin trials
    for two policies against 10/10 with this law (10/10 floating). The mount's damping stays in the
    model, integrated implicitly (a light hand on a stiff rotational damper is unstable explicitly at
    2 ms), and is given back in the applied force; the law is in the controller's frame (the
    believed base), as the wrist the policy saw.
    """

    def __init__(self, model: mujoco.MjModel, cfg: ControlConfig, base_R: np.ndarray, wrist_body: int):
        self.joints = np.array([model.joint(PREFIX + n).id for n in WRIST_JOINTS])
        self.dofs = model.jnt_dofadr[self.joints].copy()
        self.damping = model.dof_damping[self.dofs].copy()
        self.kp, self.kv, self.limit = wrist_gains(cfg)
        self.base_R = np.asarray(base_R, dtype=float)
        self.wrist_body = wrist_body
        self._v = np.zeros(6)

    def wrench(self, model: mujoco.MjModel, data: mujoco.MjData, u: np.ndarray, calib: np.ndarray):
        """The training's wrist force and torque (world frame) on the hand now, toward coordinates ``u``."""
        b = self.wrist_body
        Rw = calib[:3, :3] @ self.base_R  # the floating wrist's axes, in the world
        R = Rw.T @ data.xmat[b].reshape(3, 3)
        pos = Rw.T @ (data.xpos[b] - calib[:3, 3])
        ang = Rotation.from_matrix(R).as_euler("XYZ")
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, b, self._v, 0)
        ca, sa, cb, sb = np.cos(ang[0]), np.sin(ang[0]), np.cos(ang[1]), np.sin(ang[1])
        # the hinge axes (x, then y turned by the first angle, then z by both), in the wrist's axes
        A = np.array([[1.0, 0.0, sb], [0.0, ca, -sa * cb], [0.0, sa, ca * cb]])
        rates = np.linalg.solve(A, Rw.T @ self._v[:3])
        x = np.concatenate([pos, ang])
        xd = np.concatenate([Rw.T @ self._v[3:], rates])
        Q = np.clip(self.kp * (u - x) - self.kv * xd, -self.limit, self.limit)
        return Rw @ Q[:3], Rw @ np.linalg.solve(A.T, Q[3:])

    def apply(self, model: mujoco.MjModel, data: mujoco.MjData, u: np.ndarray, calib: np.ndarray) -> None:
        """Set the mount joints' generalized forces for the next physics step."""
        force, torque = self.wrench(model, data, u, calib)
        axes = data.xaxis[self.joints]
        gen = np.concatenate([axes[:3] @ force, axes[3:] @ torque])
        data.qfrc_applied[self.dofs] = gen + self.damping * data.qvel[self.dofs]


class FlangePath:
    """Where the flange goes between policy steps (``rollout.wrist=compliant``), in the floating
    wrist's six coordinates (position along ``base_R``'s axes, the three hinge angles): the policy's
    target ``u`` through a first-order lag of time constant ``kv / kp``, the training's wrist gains.

    Why: the hand on the mount feels the training's wrist PD ``kp (u - x) - kv x'`` (:class:`MountLaw`).
    With ``kp f + kv f' = kp u`` that is ``kp (f - x) - kv (x' - f')``, the force of a spring and damper
    to a flange at ``f``: the path on which the flange carries the hand as the trained wrist moved, in free
    space and in contact alike, so the mount stays near its rest. (A path of the free floating hand
    instead puts a second lag behind the first: 5-15 mm off the trained path on the mug's approach.)
    """

    def __init__(self, cfg: ControlConfig):
        kp, kv, _ = wrist_gains(cfg)
        self.tau = kv / kp
        self.q = np.zeros(6)

    def reset(self, q: np.ndarray) -> None:
        self.q = np.array(q, dtype=float)

    def step(self, target: np.ndarray, dt: float) -> np.ndarray:
        """One period toward ``target`` (held over the period: the lag's exact step); the new coordinates."""
        decay = np.exp(-dt / np.maximum(self.tau, 1e-9))
        self.q = target + (self.q - target) * decay
        return self.q


# -- the environment -------------------------------------------------------------------------------
@dataclass
class Timing:
    """Per servo cycle: the whole cycle (IK + safety + physics), the IK + safety step alone; per
    policy step: observation to the first command (policy inference included)."""

    cycle: list[float] = field(default_factory=list)
    ik_safety: list[float] = field(default_factory=list)
    obs_to_command: list[float] = field(default_factory=list)


class TwinEnv(GraspEnv):
    """:class:`GraspEnv` on the UR5e twin (see the module docstring). ``info["trial"]`` of a
    trial's last step also says whether it ended on a safety stop (``safety_rule``) or out of
    reach (``unreachable``).

    Args:
        task, cfg, mode, seed: as :class:`GraspEnv`.
        rollout: the arm's base, mount, tolerance and safety limits.
        record_commands: keep every servo cycle's commanded and reached wrist (the RolloutLog's record).
        observe_object: ``(env, state) -> (T_object, v_object)`` the policy sees (default: the
            simulator's; :mod:`gen2real.rollout.tracking` gives the tracker's).
        wrap_backends: ``(sim_arm, sim_hand) -> (arm, hand)``: the backends the safety layer
            commands each trial (default the twin's own; on hardware, the real drivers with the
            twin following, :mod:`gen2real.rollout.hardware`).
        start_speed: rad/s of the move to a trial's first configuration (the twin jumps there).
    """

    def __init__(self, task: GraspTask, cfg: ControlConfig, rollout: RolloutConfig, mode="residual",
                 seed: int | None = None, record_commands: bool = False, observe_object=None,
                 wrap_backends=None, start_speed: float = 0.3):  # fmt: skip
        super().__init__(task, cfg, mode=mode, seed=seed)
        self.wrap_backends = wrap_backends
        self.start_speed = start_speed
        self.rollout = rollout
        floating = self.gm
        self._floating_act_joints = floating.hand_act_joints
        self.twin = build_twin(task.robot, task, cfg, rollout, floating.base_R, floating)
        self.gm = self.twin.grasp
        self.model = self.twin.grasp.model
        self.data = mujoco.MjData(self.model)
        self._tip_index = {int(b): k for k, b in enumerate(self.gm.tip_bodies)}
        self.period = 1.0 / ur5e.SERVO_HZ
        self.n_servo = max(1, round(1.0 / (cfg.control_hz * self.period)))
        # the controller's IK knows the arm alone, in its base frame (as the real controller does)
        self.ik = ArmIK(mujoco.MjModel.from_xml_string(ur5e.arm_only_model()), dt=self.period)
        self.arm, self.hand = SimArm(self), SimHand(self)
        self.safety: SafetyLayer | None = None
        self.events: list = []
        self.timing = Timing()
        self.record_commands = record_commands
        self.commands: list[dict] = []
        self.observe_object = observe_object
        self.object_noise = observe_object is None  # the tracker's own error is the sensor's noise
        joints = task.robot.joints
        act_joints = [task.robot.actuators[d.actuator] for d in self.twin.hand_calibration.dofs]
        self._reg_from_J = np.array([joints.index(j) for j in act_joints])  # register dof -> index into J joints
        self._reg_from_h = np.array([self._floating_act_joints.index(j) for j in act_joints])  # into a targets() h
        self._home = np.array(rollout.home_q, dtype=float)
        self._calib = np.eye(4)
        self._B = self.twin.base_T_world.copy()  # the world's base (nominal until a trial draws it)
        self._unreachable: str | None = None
        self._t_obs: float | None = None
        self._stop_event = None
        self.path = FlangePath(cfg)
        self.mount = (MountLaw(self.model, cfg, floating.base_R, self.gm.wrist_body)
                      if rollout.wrist == "compliant" else None)  # fmt: skip
        self.nominal_q = check_reachable(self.ik, self._home, self._base_targets(self.reference.T_world_wrist))

    # -- frames ---------------------------------------------------------------------------------
    def _base_targets(self, T_world_wrist: np.ndarray) -> np.ndarray:
        """Flange targets in the (true) base frame, the IK's, for wrist targets in the world."""
        return np.einsum("ij,njk->nik", np.linalg.inv(self._B), self._flange_targets(T_world_wrist))

    def _flange_targets(self, T_world_wrist: np.ndarray) -> np.ndarray:
        """Flange targets in the world model (the true base) for wrist targets the controller
        computed with the nominal base."""
        inv_mount = np.linalg.inv(self.twin.T_flange_wrist)
        return np.einsum("ij,njk,kl->nil", self._calib, np.asarray(T_world_wrist).reshape(-1, 4, 4), inv_mount)

    def _draw_base(self) -> None:
        """Displace the arm's base within its calibration tolerance (the world's; the controller
        keeps the nominal)."""
        r = self.rollout
        g = self._rng
        d = calibration_error(g, r.base_tolerance_m, r.base_tolerance_deg)
        B = self.twin.base_T_world
        true = B @ d
        self._B = true
        m = self.model
        m.body_pos[self.twin.arm_base_body] = true[:3, 3]
        m.body_quat[self.twin.arm_base_body] = mujoco_quat(true[:3, :3])
        self._calib = true @ np.linalg.inv(B)

    # -- GraspEnv hooks -------------------------------------------------------------------------
    def _start(self, ep) -> None:
        if self.safety is not None:
            self.safety.close()
        self._draw_base()
        self._unreachable = None
        q0 = self.nominal_q[0]
        try:
            qs = check_reachable(self.ik, self._home, self._base_targets(ep.T_world_wrist))
            q0 = qs[0]
        except UnreachableError as exc:
            self._unreachable = str(exc)
        self.arm = SimArm(self)
        self.hand = SimHand(self)
        n = len(self.twin.hand_calibration.dofs)
        self.hand.set_forces(np.full(n, self.rollout.hardware.hand_force_set))  # as connect() sets the real hand's
        self.hand.set_speeds(np.full(n, self.rollout.hardware.hand_speed))
        arm, hand = self.wrap_backends(self.arm, self.hand) if self.wrap_backends else (self.arm, self.hand)
        if self._unreachable is None:
            arm.move_j(q0, self.start_speed)
        else:
            self.arm.move_j(q0)
        d = self.data
        d.qpos[self.gm.hand_qpos] = ep.joints[0]
        self.hand.place(ep.joints[0][self._reg_from_J])
        self._ik_q = q0.copy()
        self.ik.reset()
        self.path.reset(self._anchor_coords[0])
        self._w_last = self._anchor_coords[0].copy()
        mujoco.mj_kinematics(self.model, d)
        self._T_flange_cmd = self._B @ self.ik.flange(self._ik_q)
        # the watchdog's clock: the simulator's in the twin's own world (it waits for the policy and its
        # perception, and so does the arm in it); the wall's when real hardware is commanded
        clock = time.monotonic if self.wrap_backends else (lambda: float(self.data.time))
        self.safety = SafetyLayer(arm, hand, self.rollout.safety, self.period, self.twin.T_flange_wrist,
                                  hand_dofs=len(self.twin.hand_calibration.dofs), clock=clock)  # fmt: skip
        self.safety.start(q0, self.hand.registers(ep.joints[0][self._reg_from_J]))
        self._stop_event = None
        self._t_obs = None

    def _actuate(self, w: np.ndarray, h: np.ndarray) -> None:
        """One policy step on the arm: the hand command, then ``n_servo`` servo cycles toward the
        wrist target, each IK + safety + one physics step. With the trial's command delay
        (``control.randomize.action_delay_s``, as in training), the first cycles still servo toward
        the last command and the hand gets its new one when the delay has passed."""
        if self._stop_event is not None or self._unreachable is not None:  # stopped: the world runs on, uncommanded
            self._physics(self.n_servo)
            return
        target = self._flange_targets(wrist_pose(self.gm.base_R, w))[0]
        start = self._T_flange_cmd
        self._B_inv = np.linalg.inv(self._B)
        compliant = self.rollout.wrist == "compliant"
        if not compliant:
            slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([start[:3, :3], target[:3, :3]])))
        lag = min(self.n_servo - 1, round(float(self.physics.get("action_delay_s", 0.0)) / self.period))
        n = self.n_servo - lag
        done = 0
        try:
            for i in range(1, self.n_servo + 1):
                t0 = time.perf_counter()
                k = max(0, i - lag)  # cycles since the command arrived
                if i == lag + 1:
                    self.safety.hand_command(self.hand.registers(h[self._reg_from_h]))
                if compliant:  # the flange on the lagged target (FlangePath), ramped as in training
                    ramp = (k / n) if self.cfg.wrist_ramp else float(k > 0)
                    u = self._w_last + (w - self._w_last) * ramp
                    T = self._flange_targets(wrist_pose(self.gm.base_R, self.path.step(u, self.period)))[0]
                else:  # linear in position, slerp in rotation, from the last target to this one
                    s = k / n
                    T = np.eye(4)
                    T[:3, :3] = slerp([s]).as_matrix()[0]
                    T[:3, 3] = (1 - s) * start[:3, 3] + s * target[:3, 3]
                self._ik_q = self.ik.step(self._ik_q, self._B_inv @ T)
                self.safety.servo(self._ik_q)
                t1 = time.perf_counter()
                if i == 1 and self._t_obs is not None:
                    self.timing.obs_to_command.append(t1 - self._t_obs)
                self.hand.advance(self.period)
                if self.mount is not None:
                    self.mount.apply(self.model, self.data, u, self._calib)
                mujoco.mj_step(self.model, self.data)
                self.arm.after_step()
                self.timing.ik_safety.append(t1 - t0)
                self.timing.cycle.append(time.perf_counter() - t0)
                done = i
                if self.record_commands:
                    self._record(T)
            self._T_flange_cmd = T if compliant else target
            self._w_last = np.array(w, dtype=float)
        except SafetyStop as stop:
            self._stop_event = stop.event
            self.events.append((stop.event, float(self.data.time)))
            if self.n_servo > done:
                self._physics(self.n_servo - done)

    def _physics(self, steps: int) -> None:
        """``steps`` physics steps with the arm stopped: the mount holds the hand to the stopped flange
        (its law toward the flange's coordinates, :class:`MountLaw`)."""
        if self.mount is None:
            mujoco.mj_step(self.model, self.data, nstep=steps)
            return
        for _ in range(steps):
            self.mount.apply(self.model, self.data, self.path.q, self._calib)
            mujoco.mj_step(self.model, self.data)

    def _record(self, T_cmd: np.ndarray) -> None:
        d = self.data
        Tw = np.eye(4)
        Tw[:3, :3], Tw[:3, 3] = d.xmat[self.gm.wrist_body].reshape(3, 3), d.xpos[self.gm.wrist_body]
        cmd = T_cmd @ self.twin.T_flange_wrist
        self.commands.append({"t": float(d.time), "wrist_cmd": cmd, "wrist": Tw,
                              "q_cmd": d.ctrl[self.gm.wrist_act].copy(),
                              "q": d.qpos[self.gm.wrist_qpos].copy(), "hand_cmd": d.ctrl[self.twin.register_act].copy(),
                              "hand": d.qpos[self.hand.joint_qpos].copy()})  # fmt: skip

    def step(self, action):
        obs, r, term, trunc, info = super().step(action)
        self._t_obs = time.perf_counter()
        failed = self._stop_event is not None or self._unreachable is not None
        if "trial" in info:  # a stopped trial runs to its end uncommanded: its criteria are measured as evaluate's
            info["trial"]["safety_rule"] = self._stop_event.rule if self._stop_event else ""
            info["trial"]["unreachable"] = bool(self._unreachable)
            if failed:
                info["trial"]["success"] = False
                info["is_success"] = False
            if self.safety is not None:
                info["trial"].update({f"peak_{k}": v for k, v in self.safety.peak.items()})
                self.safety.rest()
        return obs, r, term, trunc, info

    def _obs(self, state: dict | None = None, finite: bool = True) -> np.ndarray:
        """The policy's observation: the wrist where the controller believes it is (the nominal
        base, :meth:`GraspEnv.believed`), the object from :attr:`observe_object` (default: the simulator)."""
        if not finite:
            return super()._obs(state, finite)
        s = dict(state) if state is not None else self.believed(self.state())
        if self.observe_object is not None:
            s["T_object"], s["v_object"] = self.observe_object(self, s)
        return super()._obs(s, finite)

    def arm_link_poses(self) -> dict[str, np.ndarray]:
        """Each arm link's pose in the world (``/tf``)."""
        d, out = self.data, {}
        for j in ur5e.JOINTS:
            b = self.model.body(f"{ARM_PREFIX}{j}_link").id
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = d.xmat[b].reshape(3, 3), d.xpos[b]
            out[j] = T
        return out

    def close(self) -> None:
        if self.safety is not None:
            self.safety.close()
        super().close()
