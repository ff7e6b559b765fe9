"""What makes the twin's hand move as the trained one did: the flange's lagged path (the hand on
the mount's springs then feels the training's wrist PD force), the IK's feedforward on a moving
target, and the hand's force model (the RH56's full scale in the MJCF, FORCE_ACT from the
actuators' load, the grip held at FORCE_SET)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from gen2real.robot.config import RobotConfig
from gen2real.rollout.twin import FlangePath, MountLaw, actuator_levers


def _pd_mass(kp, kv, m, dt, u, f=None, fd=None, push=None):
    """A mass ``m`` driven by ``kp (u - x) - kv x'`` (``f`` None: the training's floating wrist) or
    by springs ``kp (f - x) - kv (x' - f')`` to a moving base (the twin's mount), plus an external
    ``push(t, x)`` (a contact), integrated semi-implicitly at ``dt``; returns x(t)."""
    x = v = 0.0
    out = []
    for k in range(len(u)):
        ext = push(x) if push else 0.0
        force = kp * (u[k] - x) - kv * v if f is None else kp * (f[k] - x) - kv * (v - fd[k])
        v += dt * (force + ext) / m
        x += dt * v
        out.append(x)
    return np.array(out)


def test_the_hand_on_the_lagged_flange_feels_the_trained_wrist_force(quick):
    """On the flange path ``kp f + kv f' = kp u``: the hand moves as the floating wrist did, in free
    space and against a contact alike; the free floating hand's path as the flange (the old design)
    does not."""
    c = quick.control
    kp, kv, m, dt = c.wrist_kp_pos, c.wrist_kv_pos, 0.6, 1e-4
    n_step = round(1 / (c.control_hz * dt))
    u = np.repeat([0.0, 0.01, 0.03, 0.03, 0.02, 0.05, 0.05, 0.05], n_step)  # a policy's step targets, m
    path = FlangePath(c)
    path.reset(np.zeros(6))
    f = np.array([path.step(np.full(6, uk), dt)[0] for uk in u])
    fd = np.gradient(f, dt)
    wall = lambda x: -5e4 * max(0.0, x - 0.04)  # a stiff contact at 4 cm  # noqa: E731
    for push in (None, wall):
        trained = _pd_mass(kp, kv, m, dt, u, push=push)
        on_arm = _pd_mass(kp, kv, m, dt, u, f=f, fd=fd, push=push)
        assert np.abs(on_arm - trained).max() < 2e-4, np.abs(on_arm - trained).max()  # m
    free = _pd_mass(kp, kv, m, dt, u)  # the free floating hand as the flange's path: a second lag
    double = _pd_mass(kp, kv, m, dt, u, f=free, fd=np.gradient(free, dt))
    assert np.abs(double - _pd_mass(kp, kv, m, dt, u)).max() > 2e-3


def test_the_mount_applies_the_training_wrist_pd(box, quick):
    """The mount's law is the floating wrist's PD actuators' force, joint by joint, at turned wrists
    (where springs on the deviation from the flange are off), moving, and at the force limits."""
    from gen2real.config.schema import RandomizeConfig
    from gen2real.control.env import GraspEnv

    c = quick.control.model_copy(update={"randomize": RandomizeConfig.none()})
    env = GraspEnv(box, c, mode="replay", seed=0)
    env.reset(seed=0)
    m, d, gm = env.model, env.data, env.gm
    law = MountLaw(m, c, gm.base_R, gm.wrist_body)
    g = np.random.default_rng(4)
    for k in range(12):
        d.qpos[gm.wrist_qpos] = np.r_[g.uniform(-0.2, 0.2, 3), g.uniform(-0.6, 0.6, 3)]
        d.qvel[gm.wrist_dof] = np.r_[g.uniform(-0.3, 0.3, 3), g.uniform(-2.0, 2.0, 3)]
        far = 10.0 if k % 4 == 3 else 1.0  # every fourth target far off: the force limits
        u = d.qpos[gm.wrist_qpos] + far * np.r_[g.uniform(-0.05, 0.05, 3), g.uniform(-0.3, 0.3, 3)]
        d.ctrl[gm.wrist_act] = u
        mujoco.mj_forward(m, d)
        trained = d.qfrc_actuator[gm.wrist_dof]
        force, torque = law.wrench(m, d, u, np.eye(4))
        axes = d.xaxis[law.joints]
        mine = np.r_[axes[:3] @ force, axes[3:] @ torque]
        np.testing.assert_allclose(mine, trained, atol=1e-6 * max(1.0, np.abs(trained).max()))


def test_the_ik_follows_a_moving_target_without_the_proportional_lag():
    from gen2real.robot import ur5e
    from gen2real.robot.arm_ik import ArmIK

    ik = ArmIK(mujoco.MjModel.from_xml_string(ur5e.arm_only_model()))
    q = np.array([0.0, -1.2, 1.6, -1.9, -1.5708, 0.0])
    T0 = ik.flange(q)
    v = np.array([0.0, 0.15, 0.0])  # m/s, a steady sweep
    errs = []
    for k in range(1, 400):
        T = T0.copy()
        T[:3, 3] = T0[:3, 3] + v * k * ik.dt
        q = ik.step(q, T)
        errs.append(np.linalg.norm(ik.flange(q)[:3, 3] - T[:3, 3]))
    lag = np.linalg.norm(v) * ik.dt / ik.servo_gain  # what a proportional step alone keeps (1 mm)
    assert np.median(errs[200:]) < 0.1 * lag, (np.median(errs[200:]), lag)


def test_the_hand_models_limits_are_the_rh56_full_scale():
    """Each actuator's force limit is FORCE_ACT's 1000 units at its fingertip (the calibration's N per
    unit of its dof), within 2 %."""
    robot = RobotConfig.load("inspire_right")
    m = mujoco.MjModel.from_xml_path(str(robot.model_path))
    levers = actuator_levers(m, robot)
    units = dict(zip([d.actuator for d in robot.hardware.dofs], robot.hardware.force_units(), strict=True))
    for act, lever in levers.items():
        tip, full = m.actuator(act).forcerange[1] / lever, 1000 * units[act]
        assert full * 0.98 <= tip <= full, (act, tip, full)


@pytest.fixture
def closing(box, quick):
    """The twin at the start of a replay trial, its hand told to close fully."""
    from gen2real.rollout.twin import TwinEnv

    env = TwinEnv(box, quick.control, quick.rollout, mode="replay", seed=0)
    env.reset(seed=1)
    env.hand.set_angles(np.zeros(6, dtype=int))  # register 0: closed
    yield env
    env.close()


def _run(env, seconds):
    for _ in range(round(seconds / env.period)):
        env.hand.advance(env.period)
        mujoco.mj_step(env.model, env.data)


def test_force_act_reads_each_actuators_load_at_its_fingertip(closing):
    env = closing
    _run(env, 0.1)
    load = np.abs(env.data.actuator_force[env.twin.register_act])
    expect = load / (env.twin.register_levers * env.twin.hand_calibration.force_units())
    assert load.max() > 0 and np.array_equal(env.hand.read().force, np.rint(expect).astype(int))


def test_a_finger_at_force_set_stops_closing_and_keeps_its_command(closing, monkeypatch):
    """The RH56's firmware stops a finger whose FORCE_ACT reached FORCE_SET; its lead screw holds the
    grip: the command stays where it was (a command reset to the finger's angle would drop the grip)."""
    env = closing
    env.hand.set_forces(np.full(6, 400))
    _run(env, 0.05)
    ctrl = env.data.ctrl[env.twin.register_act].copy()
    monkeypatch.setattr(
        env.hand, "_force", lambda: np.array([400, 0, 0, 0, 0, 0])
    )  # the little finger meets the object
    _run(env, 0.05)
    after = env.data.ctrl[env.twin.register_act]
    assert after[0] == ctrl[0]  # held, not relaxed to its joint angle
    assert np.all(np.abs(after[1:] - ctrl[1:]) > 0.01)  # the others close on
