"""The grasping environment: its observation, both action spaces, the PD wrist, the random
trials moving the anchor with the object, and the three action modes."""

import numpy as np
import pytest

from gen2real.control.env import GraspEnv
from gen2real.control.synthetic import box_task


@pytest.fixture(scope="module")
def task(control_cfg):
    return box_task(control_cfg)


def test_observation_is_the_papers_state(task, control_cfg):
    env = GraspEnv(task, control_cfg, seed=0)
    obs, _ = env.reset(seed=0)
    K = 5
    assert env.observation_space.shape == obs.shape == (24 + 15 + 15 + K + 21 + 9,)
    s = env.state()
    assert np.allclose(obs[:12], s["q"], atol=1e-6) and np.allclose(obs[12:24], s["qd"], atol=1e-6)
    assert np.allclose(obs[24:27], s["T_wrist"][:3, 3], atol=1e-6)
    assert np.allclose(obs[39:42], s["T_object"][:3, 3], atol=1e-6)
    ep = env._ep
    anchor = obs[54 + K : 54 + K + 21]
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
    assert np.allclose(s["T_wrist"], env._ep.T_world_wrist[0], atol=1e-6)  # the hand starts on the anchor
    other = GraspEnv(task, control_cfg, seed=3)
    assert other.reset(seed=3)[1]["motion"] == info["motion"]  # seeded


@pytest.mark.parametrize("space, n_hand", [("actuators6", 6), ("joints12", 12)])
def test_action_spaces(task, control_cfg, space, n_hand):
    cfg = control_cfg.model_copy(update={"action_space": space})
    env = GraspEnv(task, cfg, seed=0)
    assert env.action_space.shape == (6 + n_hand,)
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape)
    a[6:] = 1.0  # close every driven joint by the residual
    for _ in range(10):
        env.step(a)
    q = env.state()["q"]
    names = task.robot.joints
    follower = names.index("index_intermediate_joint")
    source = names.index("index_proximal_joint")
    coupled = 1.06399 * q[source] - 0.04545
    if space == "actuators6":
        assert abs(q[follower] - coupled) < 0.02  # the coupling equality holds
        assert env.model.neq > 0
    else:
        assert env.model.neq == 0  # independent joints: no couplings left
        assert len(env.gm.hand_act) == 12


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
