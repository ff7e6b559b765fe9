"""Every robot hand in ``configs/robots/`` (the Inspire and the three-finger ``tri_right``), one
parametrized test each: its model agrees with its config and its actuators drive the coupled
joints (tests/robot/test_kinematics.py: its kinematics agree with MuJoCo's)."""

from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch

from gen2real.robot.config import RobotConfig, robot_names
from gen2real.robot.render import WRIST_JOINTS

ROBOTS = robot_names()
#: what each hand is: joints, actuators, fingertips (a config edited by mistake fails here)
SIZES = {"inspire_right": (12, 6, 5), "tri_right": (9, 4, 3)}


def test_the_registry_holds_two_hands_of_different_sizes():
    assert set(SIZES) <= set(ROBOTS)
    assert len({SIZES[r][:2] for r in SIZES}) == len(SIZES)


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request) -> RobotConfig:
    return RobotConfig.load(request.param)


def _model(robot: RobotConfig) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(robot.model_path))


def test_model_matches_its_config(robot):
    m = _model(robot)
    J, A, K = SIZES.get(robot.name, (len(robot.joints), len(robot.actuators), len(robot.fingertips)))
    assert (len(robot.joints), len(robot.actuators), len(robot.fingertips)) == (J, A, K)
    hinges = [m.joint(i).name for i in range(m.njnt) if m.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]
    assert sorted(j for j in hinges if j not in WRIST_JOINTS) == sorted(robot.joints)
    assert all(m.joint(w).id >= 0 for w in WRIST_JOINTS)  # the floating wrist the environment drives
    assert m.nu == A and m.neq == len(robot.couplings) == J - A
    assert [m.actuator(i).name for i in range(m.nu)] == list(robot.actuators)
    for i in range(m.nu):  # each actuator on its joint, its control range the joint's
        jid = int(m.actuator_trnid[i, 0])
        assert m.joint(jid).name == robot.actuators[m.actuator(i).name]
        assert np.allclose(m.actuator_ctrlrange[i], m.jnt_range[jid])
    assert mujoco.mjtGeom.mjGEOM_MESH not in {int(t) for t in m.geom_type}  # primitives only
    assert 0.2 < m.body_mass.sum() < 0.7


def test_actuators_drive_the_coupled_joints(robot):
    """Position targets at 20-60 % of each actuator's range: after 3 s every joint, followers
    included, is within 0.03 rad of the config's coupled joints, without self-contact."""
    m = _model(robot)
    m.opt.gravity[:] = 0  # the wrist floats: without gravity it stays put for this check
    d = mujoco.MjData(m)
    kin = robot.build()
    lo, hi = kin.lower.numpy(), kin.upper.numpy()
    target = lo + (hi - lo) * np.linspace(0.2, 0.6, len(lo))
    d.ctrl[:] = target
    for _ in range(1500):
        mujoco.mj_step(m, d)
    assert d.ncon == 0
    want = robot.full_joints(target)
    got = np.array([d.qpos[m.joint(j).qposadr[0]] for j in robot.joints])
    assert np.abs(got - want).max() < 0.03, dict(zip(robot.joints, got - want, strict=True))


def test_actuated_range_keeps_every_follower_in_its_limits(robot):
    kin = robot.build()
    assert torch.all(kin.upper > kin.lower)
    for bound in (kin.lower, kin.upper):
        full = kin.full_joints(bound[None])[0]
        assert torch.all(full >= kin.joint_lower - 1e-9) and torch.all(full <= kin.joint_upper + 1e-9)


def test_model_file_is_the_projects_own(robot):
    """Both hands ship inside the package (``package://``): no third-party file is needed."""
    assert robot.model.startswith("package://") and Path(robot.model_path).exists()
