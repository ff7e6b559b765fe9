"""The UR5e model (gen2real/robot/ur5e.py): its MuJoCo chain is the published DH chain, and the
differential IK (gen2real/robot/arm_ik.py) reaches, tracks within its limits, and refuses a pose
out of reach by naming its frame."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from gen2real.robot import ur5e
from gen2real.robot.arm_ik import ArmIK, UnreachableError, check_reachable, pose_error

HOME = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_string(ur5e.arm_only_model())


def test_zero_pose_flange_is_the_published_one():
    # UR5e at q = 0: x = a2 + a3, y = -(d4 + d6), z = d1 - d5
    assert np.allclose(ur5e.forward(np.zeros(6))[:3, 3], [-0.8172, -0.2329, 0.0628], atol=1e-9)


def test_the_mujoco_chain_is_the_dh_chain(model):
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ur5e_flange_site")
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.uniform(-math.pi, math.pi, 6)
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        T = ur5e.forward(q)
        assert np.allclose(data.site_xpos[site], T[:3, 3], atol=1e-12)
        assert np.allclose(data.site_xmat[site].reshape(3, 3), T[:3, :3], atol=1e-12)
    assert [model.joint(i).name for i in range(model.njnt)] == [f"ur5e_{j}" for j in ur5e.JOINTS]
    assert np.allclose(model.jnt_range, [[-2 * math.pi, 2 * math.pi]] * 6)
    assert math.isclose(sum(model.body_mass), sum(ur5e.LINK_MASS), rel_tol=1e-9)


def test_forward_refuses_bad_joint_angles():
    with pytest.raises(ValueError, match="6 finite joint angles"):
        ur5e.forward(np.array([0.0, np.nan, 0, 0, 0, 0]))
    with pytest.raises(ValueError, match="6 finite joint angles"):
        ur5e.forward(np.zeros(5))


def test_ik_reaches_a_pose_and_tracks_a_moving_target_within_the_limits(model):
    ik = ArmIK(model)
    T0 = ik.flange(HOME)
    target = T0.copy()
    target[:3, 3] += [0.1, 0.05, -0.1]
    r = ik.reach(HOME, target)
    assert r.position_error < 5e-4 and r.rotation_error < 5e-3
    assert np.allclose(ur5e.forward(r.q)[:3, 3], target[:3, 3], atol=5e-4)  # the DH chain agrees
    # 500 Hz servo steps along a 10 cm circle in 2 s: joint speed and acceleration stay in bounds
    ik.reset()
    q, qs, errs = HOME.copy(), [HOME.copy()], []
    for k in range(1000):
        s = k / ur5e.SERVO_HZ
        T = T0.copy()
        T[:3, 3] += [0.1 * math.cos(math.pi * s) - 0.1, 0.1 * math.sin(math.pi * s), 0.0]
        q = ik.step(q, T)
        qs.append(q.copy())
        errs.append(pose_error(ik.flange(q), T)[0])
    qs = np.array(qs)
    vel = np.diff(qs, axis=0) * ur5e.SERVO_HZ
    acc = np.diff(vel, axis=0) * ur5e.SERVO_HZ
    assert np.abs(vel).max() <= max(ur5e.MAX_SPEED) + 1e-6
    assert np.abs(acc).max() <= max(ik.limits.acceleration) * 1.001
    assert max(errs[100:]) < 0.01  # within 1 cm of a target moving at 16 cm/s, one period behind


def test_a_pose_out_of_reach_is_named_before_any_motion(model):
    ik = ArmIK(model)
    T0 = ik.flange(HOME)
    near, far = T0.copy(), T0.copy()
    near[:3, 3] += [0.05, 0.0, 0.0]
    far[:3, 3] = [1.2, 0.0, 0.3]  # 1.24 m from the base: past the 0.85 m reach
    path = check_reachable(ik, HOME, np.stack([near, near]))
    assert path.shape == (2, 6)
    with pytest.raises(UnreachableError, match=r"frame 2 of 3 is out of the arm's reach.*rollout\.base_T_world"):
        check_reachable(ik, HOME, np.stack([near, near, far]))
    with pytest.raises(ValueError, match="finite"):
        check_reachable(ik, HOME, np.full((1, 4, 4), np.nan))
