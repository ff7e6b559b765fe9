"""The grasping environment, for every robot hand: its observation, both action spaces, the PD
wrist, the random trials moving the anchor with the object, and the three action modes."""

import numpy as np
import pytest

from gen2real.config.schema import ControlConfig
from gen2real.control.env import GraspEnv, observation_parts
from gen2real.control.synthetic import box_task
from gen2real.robot.config import robot_names

#: joints J, actuators A, fingertips K of each hand (tests/robot/test_hand_models.py checks them)
SIZES = {"inspire_right": (12, 6, 5), "tri_right": (9, 4, 3)}


def _nominal(cfg: ControlConfig) -> ControlConfig:
    """``cfg`` in the nominal world: no physics drawn, no sensor noise, no delay (control.randomize none)."""
    from gen2real.config.schema import RandomizeConfig

    return cfg.model_copy(update={"randomize": RandomizeConfig.none()})


@pytest.fixture(scope="module", params=robot_names())
def task(request, control_cfg):
    return box_task(control_cfg, robot=request.param)


def test_observation_is_the_papers_state(task, control_cfg):
    env = GraspEnv(task, _nominal(control_cfg), seed=0)  # no sensor noise: the observation is the state
    obs, _ = env.reset(seed=0)
    J, _, K = SIZES[task.robot.name]
    assert env.observation_space.shape == obs.shape == (2 * J + 15 + 15 + K + 9 + J + 9,)
    parts = observation_parts(task.robot)
    assert sum(parts.values()) == obs.shape[0] and parts["fingertip_forces"] == K
    s = env.believed(env.state())  # the wrist where the controller believes it is
    assert np.allclose(obs[:J], s["q"], atol=1e-6) and np.allclose(obs[J : 2 * J], s["qd"], atol=1e-6)
    assert np.allclose(obs[2 * J : 2 * J + 3], s["T_wrist"][:3, 3], atol=1e-6)
    assert np.allclose(obs[2 * J + 15 : 2 * J + 18], s["T_object"][:3, 3], atol=1e-6)
    ep = env._ep
    anchor = obs[2 * J + 30 + K : 2 * J + 30 + K + 9 + J]
    assert np.allclose(anchor[:3], ep.T_world_wrist[1][:3, 3], atol=1e-6)  # the commanded step's anchor
    assert np.allclose(anchor[9:], ep.joints[1], atol=1e-6)
    assert np.allclose(obs[-9:-6], ep.T_world_object[1][:3, 3], atol=1e-6)


def test_random_trial_moves_anchor_and_object_together(task, control_cfg):
    env = GraspEnv(task, control_cfg, seed=3)
    _, info = env.reset(seed=3)
    dx, dy, yaw = info["motion"]
    assert abs(dx) <= 0.03 and abs(dy) <= 0.03 and abs(np.degrees(yaw)) <= 20 and (dx, dy) != (0.0, 0.0)
    s = env.state()
    nominal = np.linalg.inv(task.T_world_object0) @ task.reference.T_world_wrist[0]
    moved = np.linalg.inv(s["T_object"]) @ env._ep.T_world_wrist[0]
    assert np.allclose(nominal, moved, atol=1e-6)  # the anchor keeps its pose relative to the object
    seen = env.believed(s)["T_wrist"]
    assert np.allclose(seen, env._ep.T_world_wrist[0], atol=1e-6)  # the hand starts on the anchor, as believed
    other = GraspEnv(task, control_cfg, seed=3)
    assert other.reset(seed=3)[1]["motion"] == info["motion"]  # seeded


@pytest.mark.parametrize("space", ["actuators", "joints", "actuators6", "joints12"])
def test_action_spaces(task, control_cfg, space):
    """``actuators``: the hand's A actuators, couplings kept; ``joints``: all J joints on their
    own; the old names (``actuators6``, ``joints12``) mean the same for any hand."""
    cfg = control_cfg.model_copy(update={"action_space": space})
    J, A, _ = SIZES[task.robot.name]
    by_joints = space.startswith("joints")
    env = GraspEnv(task, cfg, seed=0)
    assert env.action_space.shape == (6 + (J if by_joints else A),)
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape)
    a[6:] = 1.0  # close every driven joint by the residual
    for _ in range(10):
        env.step(a)
    q = env.state()["q"]
    names = task.robot.joints
    if not by_joints:
        for c in task.robot.couplings:  # every coupling equality holds
            coupled = c.multiplier * q[names.index(c.source)] + c.offset
            assert abs(q[names.index(c.follower)] - coupled) < 0.02, c
        assert env.model.neq == len(task.robot.couplings) > 0
    else:
        assert env.model.neq == 0  # independent joints: no couplings left
        assert len(env.gm.hand_act) == J


def test_old_action_space_names_load_as_the_new_ones():
    assert ControlConfig.model_validate({"action_space": "actuators6"}).action_space == "actuators"
    assert ControlConfig.model_validate({"action_space": "joints12"}).action_space == "joints"
    with pytest.raises(ValueError, match="actuators"):
        ControlConfig.model_validate({"action_space": "fingers"})


def test_an_anchor_for_another_hand_is_a_clear_error(control_cfg):
    from dataclasses import replace

    other = box_task(control_cfg, robot="tri_right")
    inspire = box_task(control_cfg, robot="inspire_right")
    with pytest.raises(ValueError, match=r"9 joints and 4 actuators.*inspire_right has 12 joints and 6 actuators"):
        GraspEnv(replace(inspire, reference=other.reference), control_cfg)


def test_pd_wrist_tracks_and_gravity_is_compensated(task, control_cfg):
    env = GraspEnv(task, control_cfg, mode="replay", seed=0)
    env.reset(seed=0, options={"motion": (0.0, 0.0, 0.0)})
    errs = []
    for _ in range(env._ep.steps - 1):
        _, _, term, trunc, _ = env.step(np.zeros(env.action_space.shape))
        k = env._t
        errs.append(np.linalg.norm(env.state()["T_wrist"][:3, 3] - env._ep.T_world_wrist[k][:3, 3]))
        if term or trunc:
            break
    assert np.mean(errs) < 0.01 and errs[-1] < 0.005  # holding still at the end: the PD settles


def test_modes(task, control_cfg):
    replay = GraspEnv(task, control_cfg, mode="replay", seed=0)
    replay.reset(seed=0)
    w0, h0 = replay.targets(np.zeros(replay.action_space.shape), 3)
    w1, h1 = replay.targets(np.ones(replay.action_space.shape), 3)
    assert np.allclose(w0, w1) and np.allclose(h0, h1)  # replay ignores the action
    res = GraspEnv(task, control_cfg, mode="residual", seed=0)
    res.reset(seed=0)
    w, h = res.targets(np.zeros(res.action_space.shape), 3)
    assert np.allclose(w, w0) and np.allclose(h, h0)  # zero residual = the anchor
    w2, _ = res.targets(np.r_[np.ones(3), np.zeros(res.action_space.shape[0] - 3)], 3)
    assert np.allclose(w2[:3] - w0[:3], control_cfg.residual_wrist_pos)
    ab = GraspEnv(task, control_cfg, mode="absolute", seed=0)
    ab.reset(seed=0)
    _, h_lo = ab.targets(-np.ones(ab.action_space.shape), 3)
    assert np.allclose(h_lo, ab._ctrl_lo)  # absolute: the action spans each joint's range
    with pytest.raises(ValueError, match="NaN"):
        res.step(np.full(res.action_space.shape, np.nan))


def test_a_trial_reports_success_and_each_criterion(task, control_cfg):
    env = GraspEnv(task, control_cfg.model_copy(update={"terminate_on_failure": False}), mode="replay", seed=1)
    env.reset(seed=1)
    while True:
        _, r, term, trunc, info = env.step(np.zeros(env.action_space.shape))
        assert 0.0 <= r <= 1.9
        if term or trunc:
            break
    t = info["trial"]
    assert info["is_success"] and t["success"]  # the box rests, as its reference does; the hand tracks
    assert t["max_translation_m"] < 0.005 and t["max_fingertip_position_m"] < 0.06


def test_each_trial_draws_the_wrists_calibration_error(task, control_cfg):
    """The hand lands at ``calib @ pose`` for every pose its joints are driven to, the policy sees the
    believed pose, and the error stays within ``control.randomize``; none: the nominal world."""
    from scipy.spatial.transform import Rotation

    from gen2real.config.schema import RandomizeConfig
    from gen2real.geometry.transforms import pose6

    r = control_cfg.randomize
    assert r.base_error_m > 0.0 and r.base_error_deg > 0.0  # on by default
    B = pose6(r.base_T_world)
    env = GraspEnv(task, control_cfg, mode="replay", seed=5)
    offsets = []
    for seed in range(4):
        obs, _ = env.reset(seed=seed, options={"motion": (0.0, 0.0, 0.0)})
        C = env._calib
        d = np.linalg.inv(B) @ C @ B  # the base's error, in the base's frame
        angles = Rotation.from_matrix(d[:3, :3]).as_euler("xyz", degrees=True)
        assert np.all(np.abs(angles) <= r.base_error_deg + 1e-9) and np.abs(angles).max() > 0.0
        assert np.all(np.abs(d[:3, 3]) <= r.base_error_m + 1e-9)  # about the base: its origin moves that little
        offsets.append(C[:3, 3].copy())
        for _ in range(6):
            obs, *_ = env.step(np.zeros(env.action_space.shape))
        true = env.state()["T_wrist"]
        believed = env.believed(env.state())["T_wrist"]
        assert np.allclose(true, C @ believed, atol=1e-9)
        J = len(task.robot.joints)
        assert np.allclose(obs[2 * J : 2 * J + 3], believed[:3, 3], atol=1e-5)  # the policy sees the belief
        # the PD drives the believed wrist onto the anchor, so the true hand sits off it by the error
        k = env._t
        assert np.linalg.norm(believed[:3, 3] - env._ep.T_world_wrist[k][:3, 3]) < 0.01
    assert len({tuple(np.round(o, 9)) for o in offsets}) == 4  # a new draw every trial
    nominal = GraspEnv(task, control_cfg.model_copy(update={"randomize": RandomizeConfig.none()}), seed=5)
    nominal.reset(seed=0)
    assert np.array_equal(nominal._calib, np.eye(4))
    assert np.allclose(nominal.state()["T_wrist"], nominal._ep.T_world_wrist[0], atol=1e-6)


def test_wrist_pose_inverts_wrist_coordinates():
    from scipy.spatial.transform import Rotation

    from gen2real.control.env import wrist_coordinates, wrist_pose

    base_R = Rotation.from_euler("xyz", [0.3, -1.1, 2.0]).as_matrix()
    T = np.tile(np.eye(4), (7, 1, 1))
    T[:, :3, :3] = Rotation.random(7, random_state=3).as_matrix()
    T[:, :3, 3] = np.random.default_rng(0).uniform(-1, 1, (7, 3))
    np.testing.assert_allclose(wrist_pose(base_R, wrist_coordinates(base_R, T)), T, atol=1e-12)


def test_the_wrist_target_ramps_and_the_hand_moves_at_its_speed(task, control_cfg):
    """Within one control period the wrist's PD target goes linearly from the last target to the new
    one, and each hand actuator's target moves at most a full stroke per ``hand_stroke_s``."""
    import mujoco

    env = GraspEnv(task, _nominal(control_cfg), mode="replay", seed=0)  # no command delay: every substep ramps
    env.reset(seed=0, options={"motion": (0.0, 0.0, 0.0)})
    gm, d = env.gm, env.data
    w0, h0 = d.ctrl[gm.wrist_act].copy(), d.ctrl[gm.hand_act].copy()
    w = w0 + np.array([0.03, 0.0, 0.0, 0.0, 0.0, 0.1])
    h = env._ctrl_hi.copy()  # close every actuator fully
    seen = []
    real_step = mujoco.mj_step
    try:
        mujoco.mj_step = lambda m, data, nstep=1: (seen.append(data.ctrl.copy()), real_step(m, data, nstep))
        env._actuate(w, h)
    finally:
        mujoco.mj_step = real_step
    assert len(seen) == env.n_sub
    wrist = np.array([c[gm.wrist_act] for c in seen])
    frac = np.arange(1, env.n_sub + 1) / env.n_sub
    assert np.allclose(wrist, w0 + frac[:, None] * (w - w0))
    moved = seen[-1][gm.hand_act] - h0
    most = (env._ctrl_hi - env._ctrl_lo) / control_cfg.hand_stroke_s * env.n_sub * env.model.opt.timestep
    assert np.all(moved <= most + 1e-9) and np.all(moved >= 0.5 * np.minimum(most, h - h0)), (moved, most, h - h0)
    jump = control_cfg.model_copy(update={"wrist_ramp": False, "hand_stroke_s": 0.0})
    env2 = GraspEnv(task, jump, mode="replay", seed=0)
    env2.reset(seed=0, options={"motion": (0.0, 0.0, 0.0)})
    env2._actuate(w, h)
    assert np.allclose(env2.data.ctrl[gm.wrist_act], w) and np.allclose(env2.data.ctrl[gm.hand_act], h)


def test_training_draws_the_twins_base_error():
    """By default the floating wrist's error is the sim twin's: the same base, the same tolerance, the
    same draw (``calib = B d B⁻¹``), so a policy is trained for the arm it runs on."""
    from gen2real.config.schema import RandomizeConfig, RolloutConfig
    from gen2real.geometry.transforms import calibration_error, pose6
    from gen2real.rollout.run import _training_base

    r, ro = RandomizeConfig(), RolloutConfig()
    assert tuple(r.base_T_world) == tuple(ro.base_T_world)
    assert (r.base_error_m, r.base_error_deg) == (ro.base_tolerance_m, ro.base_tolerance_deg)
    from gen2real.config.schema import ControlConfig

    assert _training_base(ControlConfig(), ro)["trained_for_base"]["matches_rollout"]
    moved = ro.model_copy(update={"base_T_world": (-0.6, 0.1, 0.0, 0.0, 0.0, 180.0)})
    assert not _training_base(ControlConfig(), moved)["trained_for_base"]["matches_rollout"]
    B = pose6(r.base_T_world)
    d = calibration_error(np.random.default_rng(0), 0.003, 0.3)
    C = B @ d @ np.linalg.inv(B)
    wrist = np.array([0.0, 0.0, 0.1, 1.0])  # a wrist over the table, 0.65 m from the base
    moved_by = np.linalg.norm((C @ wrist - wrist)[:3])
    assert 0.0 < moved_by < 0.003 * np.sqrt(3) + np.deg2rad(0.3) * np.sqrt(3) * 0.67
