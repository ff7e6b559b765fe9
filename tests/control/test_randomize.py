"""Randomized physics (``control.randomize``): each trial draws friction, the object's mass and
centre of mass, the hand's gains and a command delay from the nominal model, and the policy's
sensors add noise; ``none`` is the nominal world, ``strong`` twice the default widths."""

import mujoco
import numpy as np
import pytest

from gen2real.config.schema import RANDOMIZE_STRENGTHS, RandomizeConfig
from gen2real.control.env import GraspEnv, observation_parts
from gen2real.control.synthetic import box_task


@pytest.fixture(scope="module")
def task(control_cfg):
    return box_task(control_cfg)


def _env(task, control_cfg, r: RandomizeConfig, seed=0):
    return GraspEnv(task, control_cfg.model_copy(update={"randomize": r}), mode="replay", seed=seed)


def test_strengths_scale_every_width():
    d = RandomizeConfig()
    none, strong = d.strength("none"), d.strength("strong")
    assert none.is_none and none == RandomizeConfig.none() and not d.is_none
    assert strong.friction_scale == pytest.approx(
        (1 - 2 * (1 - d.friction_scale[0]), 1 + 2 * (d.friction_scale[1] - 1))
    )
    assert strong.obs_object_position_m == pytest.approx(2 * d.obs_object_position_m)
    assert (
        strong.base_error_m == pytest.approx(2 * d.base_error_m) and strong.action_delay_s[1] == 2 * d.action_delay_s[1]
    )
    assert set(RANDOMIZE_STRENGTHS) == {"none", "default", "strong"}
    with pytest.raises(ValueError, match="unknown randomization strength"):
        d.strength("extreme")
    with pytest.raises(ValueError, match="low <= high"):
        RandomizeConfig(mass_scale=(1.2, 0.8))


def test_none_is_the_nominal_model(task, control_cfg):
    env = _env(task, control_cfg, RandomizeConfig.none())
    m = env.model
    before = m.geom_friction.copy(), m.body_mass.copy(), m.actuator_gainprm.copy(), m.actuator_biasprm.copy()
    obs, _ = env.reset(seed=1)
    assert np.array_equal(m.geom_friction, before[0]) and np.array_equal(m.body_mass, before[1])
    assert np.array_equal(m.actuator_gainprm, before[2]) and np.array_equal(m.actuator_biasprm, before[3])
    assert env._delay_sub == 0
    assert np.array_equal(obs, env._obs())  # no sensor noise: the same state reads the same


def test_the_trials_object_pose_survives_its_physics_draw(task, control_cfg):
    """A new mass re-derives the solver's constants (``mj_setConst``), which poses its data at
    qpos0: done on the trial's own data it put the object back at its nominal pose while the anchor
    had moved with it, and the hand missed. It runs on scratch data: the object starts where the
    trial moved it, and the anchor keeps its pose relative to it."""
    r = RandomizeConfig.none().model_copy(update={"mass_scale": (1.1, 1.1), "com_offset_m": 0.004})
    env = _env(task, control_cfg, r)
    env.reset(seed=2, options={"motion": (0.02, -0.01, 0.3)})
    T = env.state()["T_object"]
    assert np.allclose(T, env._G @ task.T_world_object0, atol=1e-6)
    nominal = np.linalg.inv(task.T_world_object0) @ task.reference.T_world_wrist[0]
    assert np.allclose(np.linalg.inv(T) @ env._ep.T_world_wrist[0], nominal, atol=1e-6)


def test_each_trial_draws_its_physics_from_the_nominal_model(task, control_cfg):
    r = RandomizeConfig().strength("strong")
    env = _env(task, control_cfg, r)
    m, gm = env.model, env.gm
    b, act = gm.object_body, gm.hand_act
    nom_f, nom_m = m.geom_friction.copy(), float(m.body_mass[b])
    nom_i, nom_p = m.body_inertia[b].copy(), m.body_ipos[b].copy()
    nom_g, nom_b = m.actuator_gainprm[act, 0].copy(), m.actuator_biasprm[act, 1].copy()
    seen = set()
    for seed in range(5):
        env.reset(seed=seed)
        p = env.physics
        assert r.friction_scale[0] <= p["friction_scale"] <= r.friction_scale[1]
        assert np.allclose(m.geom_friction, nom_f * p["friction_scale"])  # from the nominal, not the last trial
        assert np.isclose(m.body_mass[b], nom_m * p["mass_scale"]) and np.allclose(
            m.body_inertia[b], nom_i * p["mass_scale"]
        )
        assert np.allclose(m.body_ipos[b] - nom_p, p["com_offset_m"])
        assert np.all(np.abs(np.asarray(p["com_offset_m"])) <= r.com_offset_m)
        g = np.asarray(p["hand_gain_scale"])
        assert np.allclose(m.actuator_gainprm[act, 0], nom_g * g) and np.allclose(m.actuator_biasprm[act, 1], nom_b * g)
        assert len(set(np.round(g, 9))) == len(act)  # each actuator its own
        assert 0.0 <= p["action_delay_s"] <= r.action_delay_s[1] + m.opt.timestep / 2
        seen.add(round(p["mass_scale"], 9))
    assert len(seen) == 5
    env.reset(seed=2)
    again = dict(env.physics)
    env.reset(seed=2)
    assert env.physics == again  # a seed is a trial


def test_the_delay_holds_the_last_command(task, control_cfg, monkeypatch):
    env = _env(task, control_cfg, RandomizeConfig.none().model_copy(update={"action_delay_s": (0.012, 0.012)}))
    env.reset(seed=0)
    assert env._delay_sub == round(0.012 / env.model.opt.timestep) > 0
    ctrl = []
    real = mujoco.mj_step

    def step(m, d, nstep=1):
        for _ in range(nstep):
            ctrl.append(d.ctrl[env.gm.wrist_act].copy())
            real(m, d)

    monkeypatch.setattr("gen2real.control.env.mujoco.mj_step", step)
    before = env.data.ctrl[env.gm.wrist_act].copy()
    env.step(np.zeros(env.action_space.shape))
    assert len(ctrl) == env.n_sub
    k = env._delay_sub
    assert all(np.array_equal(c, before) for c in ctrl[:k])  # the old targets while the command is on its way
    assert not np.array_equal(ctrl[k], before) or np.array_equal(env._anchor_coords[1], before)
    assert np.allclose(env.data.ctrl[env.gm.wrist_act], env._anchor_coords[1])  # it arrives within the period


def test_the_sensors_add_noise_where_the_policy_looks(task, control_cfg):
    r = RandomizeConfig.none().model_copy(
        update={
            "obs_object_position_m": 0.003,
            "obs_joint_rad": 0.01,
            "obs_tip_force_n": 0.1,
            "obs_object_rotation_deg": 1.0,
        }
    )
    env = _env(task, control_cfg, r)
    env.reset(seed=0)
    parts = observation_parts(task.robot)
    J = parts["joints"]
    clean = env.believed(env.state())
    obs = np.stack([env._obs() for _ in range(400)])
    o = 2 * J + 15  # the object's position
    dev = obs[:, o : o + 3] - clean["T_object"][:3, 3]
    assert 0.0025 < dev.std() < 0.0035 and abs(dev.mean()) < 0.0006
    assert np.allclose(obs[:, 2 * J : 2 * J + 3], clean["T_wrist"][:3, 3], atol=1e-6)  # the arm's encoders: exact
    assert 0.008 < (obs[:, :J] - clean["q"]).std() < 0.012
    env.object_noise = False  # a real sensor (the twin's tracker) reports the object: no noise added on top
    assert np.allclose(env._obs()[o : o + 3], clean["T_object"][:3, 3], atol=1e-6)


def test_the_default_strength_trains_on_a_world_a_ur5e_and_rh56_would_meet():
    """The defaults stay moderate: friction and mass within +-20 %, gains +-10 %, a delay under a
    control period, sensor noise of a few millimetres; strong doubles them."""
    d = RandomizeConfig()
    assert 0.75 <= d.friction_scale[0] < 1.0 < d.friction_scale[1] <= 1.25
    assert 0.8 <= d.mass_scale[0] < 1.0 < d.mass_scale[1] <= 1.2
    assert d.action_delay_s[1] < 1.0 / 15.0 and 0.0 < d.obs_object_position_m <= 0.005


def test_a_lying_cylinders_centre_of_mass_stays_over_its_line_of_support(control_cfg):
    """A marker-like cylinder (9 mm radius) on its side under the strong centre-of-mass offset
    (10 mm per axis): the drawn offset keeps no part across its axis in the world's horizontal
    (1 mm there rolled the YCB marker up to 100 deg and 5 cm before the hand came near), keeps
    the parts along it and vertical, and the cylinder lies still with the hand far above it."""
    from dataclasses import replace

    import trimesh
    from scipy.spatial.transform import Rotation

    from gen2real.sim import ObjectBody

    cyl = trimesh.creation.cylinder(radius=0.009, height=0.12, sections=24)
    cyl.apply_transform(
        np.block(
            [
                [Rotation.from_euler("y", 90, degrees=True).as_matrix(), np.zeros((3, 1))],
                [np.zeros((1, 3)), np.ones((1, 1))],
            ]
        )
    )  # fmt: skip  (its axis along x)
    T_o = np.eye(4)
    T_o[2, 3] = 0.009
    task = replace(box_task(control_cfg), obj=ObjectBody((cyl.vertices, cyl.faces), ((cyl.vertices, cyl.faces),),
                   0.016), T_world_object0=T_o)  # fmt: skip
    r = RandomizeConfig.none().model_copy(update={"com_offset_m": 0.01})
    env = _env(task, control_cfg, r)
    q = env.gm.object_qpos
    along = []
    for seed in range(6):
        env.reset(seed=seed, options={"motion": (0.0, 0.0, 0.0)})
        com = np.asarray(env.physics["com_offset_m"])
        assert abs(com[1]) < 1e-6, com  # none across the axis (the cylinder's y is the world's)
        along.append(abs(com[0]))
        assert abs(com[2]) > 0.0 or abs(com[0]) > 0.0
        start = env.data.qpos[q : q + 7].copy()
        for _ in range(15):
            env.step(np.zeros(env.action_space.shape))
        now = env.data.qpos[q : q + 7]
        assert np.linalg.norm(now[:3] - start[:3]) < 1e-3, (seed, com, now[:3] - start[:3])
        assert 2 * np.degrees(np.arccos(min(1.0, abs(float(now[3:] @ start[3:]))))) < 2.0
    assert max(along) > 0.002  # along the axis the offset is drawn as before
