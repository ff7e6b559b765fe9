"""The grasping world: the table, the object (convex parts, real mass) and the floating robot
hand, as one MuJoCo model.

The hand's MJCF is attached under a frame whose rotation is ``base_R`` (the anchor's mean
wrist orientation), so the wrist's three hinges (applied x, y, z along the chain) only turn by
the anchor's deviation from it: the Euler coordinates stay far from gimbal lock for any
grasp orientation. The wrist joints get position actuators (PD: ``kp``, ``kv``) and every hand
body gravity compensation, so the PD only has to move the hand, not hold it up.

Hand action spaces (``control.action_space``; any hand, the sizes come from its robot config):
``actuators`` keeps the hand's own actuators and its coupling equalities (what the real hand
can execute: the Inspire's 6); ``joints`` removes the equalities and drives every joint with
its own position actuator (the paper's simulation: the Inspire's 12). The old names
``actuators6`` / ``joints12`` are read as these.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import mujoco
import numpy as np

from gen2real.config.schema import ACTION_SPACE_ALIASES, ControlConfig, SceneConfig
from gen2real.geometry.transforms import mujoco_quat
from gen2real.robot.config import RobotConfig
from gen2real.robot.render import WRIST_JOINTS
from gen2real.sim import ObjectBody
from gen2real.sim.scene_model import OBJECT_BODY, build_table_scene

PREFIX = "robot_"


@dataclass(frozen=True)
class GraspModel:
    """The compiled model and the indices the environment reads every step."""

    model: mujoco.MjModel
    base_R: np.ndarray  # (3, 3) rotation of the wrist joints' frame in the world
    wrist_qpos: np.ndarray  # (6,) qpos addresses of x, y, z, rx, ry, rz
    wrist_dof: np.ndarray  # (6,) dof addresses
    hand_qpos: np.ndarray  # (J,) qpos addresses, robot config joint order (J = len(robot.joints))
    hand_dof: np.ndarray  # (J,)
    wrist_act: np.ndarray  # (6,) actuator ids
    hand_act: np.ndarray  # (A,) actuator ids: A = len(robot.actuators) (actuators) or J (joints)
    hand_act_joints: tuple[str, ...]  # the joint each hand actuator drives
    object_qpos: int  # address of the object's free joint (7: position, wxyz quaternion)
    object_dof: int
    object_body: int
    wrist_body: int
    tip_sites: np.ndarray  # (K,) site ids
    tip_bodies: np.ndarray  # (K,) body ids of the fingertip links
    link_bodies: np.ndarray  # (L,) the hand's jointed bodies (per-joint position error)
    object_geoms: frozenset[int]


def hand_action_space(cfg: ControlConfig) -> str:
    """``actuators`` or ``joints``: ``cfg.action_space`` with an old name mapped to its new one
    (a config built by ``model_copy`` skips the schema's own mapping)."""
    return ACTION_SPACE_ALIASES.get(cfg.action_space, cfg.action_space)


def hand_action_size(robot: RobotConfig, cfg: ControlConfig) -> int:
    """The hand's part of the action: one per actuator, or one per joint."""
    return len(robot.joints) if hand_action_space(cfg) == "joints" else len(robot.actuators)


def build_grasp_model(
    robot: RobotConfig,
    obj: ObjectBody,
    scene_cfg: SceneConfig,
    cfg: ControlConfig,
    base_R: np.ndarray,
) -> GraspModel:
    """Compile the grasping world for ``robot`` (an MJCF hand with the floating wrist joints
    of :data:`~gen2real.robot.render.WRIST_JOINTS`) and ``obj``."""
    robot.check_simulation()
    spec = build_table_scene(obj, scene_cfg.model_copy(update={"timestep": cfg.timestep}))
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.noslip_iterations = cfg.noslip_iterations
    hand = mujoco.MjSpec.from_file(str(robot.model_path))
    hand.option.timestep = spec.option.timestep  # the world's step rules; matching it avoids an attach warning
    frame = spec.worldbody.add_frame()
    frame.quat = mujoco_quat(base_R).tolist()
    spec.attach(hand, prefix=PREFIX, frame=frame)
    for body in spec.bodies:
        if body.name.startswith(PREFIX):
            body.gravcomp = 1.0
    for i, name in enumerate(WRIST_JOINTS):
        kp, kv = (cfg.wrist_kp_pos, cfg.wrist_kv_pos) if i < 3 else (cfg.wrist_kp_rot, cfg.wrist_kv_rot)
        lim = cfg.wrist_force if i < 3 else cfg.wrist_torque
        act = spec.add_actuator(name=f"{PREFIX}{name}_pd", target=f"{PREFIX}{name}",
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)  # fmt: skip
        act.set_to_position(kp=kp, kv=kv)
        act.forcerange = [-lim, lim]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    hand_joints: tuple[str, ...]
    if hand_action_space(cfg) == "joints":
        for eq in list(spec.equalities):
            if eq.name1.startswith(PREFIX) or (eq.name1 or "").startswith(PREFIX):
                spec.delete(eq)
        followers = [j for j in robot.joints if j not in robot.actuated]
        template = spec.actuator(f"{PREFIX}{next(iter(robot.actuators))}")
        for j in followers:
            joint = spec.joint(f"{PREFIX}{j}")
            act = spec.add_actuator(name=f"{PREFIX}{j}_act", target=f"{PREFIX}{j}", trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=float(template.gainprm[0]), kv=0.0)
            act.forcerange = list(template.forcerange)
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = list(joint.range)
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        hand_joints = tuple(robot.actuated) + tuple(followers)
    else:
        hand_joints = tuple(robot.actuated)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Attach conflict")
        m = spec.compile()

    def jq(name):
        return int(m.joint(PREFIX + name).qposadr[0])

    def jd(name):
        return int(m.joint(PREFIX + name).dofadr[0])

    act_names = {j: a for a, j in robot.actuators.items()}
    hand_act = []
    for j in hand_joints:
        name = PREFIX + act_names[j] if j in act_names else f"{PREFIX}{j}_act"
        hand_act.append(m.actuator(name).id)
    obj_joint = m.body(OBJECT_BODY).jntadr[0]
    object_geoms = frozenset(g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body(OBJECT_BODY).id)
    tips = np.array([m.site(PREFIX + s).id for s in robot.fingertips])
    jointed = [b for b in range(m.nbody) if m.body(b).name.startswith(PREFIX) and m.body_jntnum[b] > 0
               and m.body(b).name != PREFIX + robot.wrist_body]  # fmt: skip
    return GraspModel(
        model=m,
        base_R=np.asarray(base_R, dtype=np.float64),
        wrist_qpos=np.array([jq(n) for n in WRIST_JOINTS]),
        wrist_dof=np.array([jd(n) for n in WRIST_JOINTS]),
        hand_qpos=np.array([jq(j) for j in robot.joints]),
        hand_dof=np.array([jd(j) for j in robot.joints]),
        wrist_act=np.array([m.actuator(f"{PREFIX}{n}_pd").id for n in WRIST_JOINTS]),
        hand_act=np.array(hand_act),
        hand_act_joints=hand_joints,
        object_qpos=int(m.jnt_qposadr[obj_joint]),
        object_dof=int(m.jnt_dofadr[obj_joint]),
        object_body=int(m.body(OBJECT_BODY).id),
        wrist_body=int(m.body(PREFIX + robot.wrist_body).id),
        tip_sites=tips,
        tip_bodies=np.array([m.site_bodyid[s] for s in tips]),
        link_bodies=np.array(jointed),
        object_geoms=object_geoms,
    )
