"""Evaluation refuses a policy trained for another hand, naming both sizes; its summary says
what each variant acted on."""

import pytest

from gen2real.control.env import GraspEnv, action_size, observation_size
from gen2real.control.evaluate import _policy, evaluate_variants
from gen2real.control.synthetic import box_task


def test_a_policy_for_another_hand_is_a_clear_error(control_cfg, tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from gen2real.control.train import NORMALIZATION_FILE, POLICY_FILE

    inspire = GraspEnv(box_task(control_cfg, robot="inspire_right"), control_cfg, seed=0)
    vec = VecNormalize(DummyVecEnv([lambda: inspire]))
    PPO("MlpPolicy", vec, n_steps=8, batch_size=8, device="cpu").save(tmp_path / POLICY_FILE)  # untrained: sizes only
    vec.save(str(tmp_path / NORMALIZATION_FILE))
    tri = GraspEnv(box_task(control_cfg, robot="tri_right"), control_cfg, seed=0)
    with pytest.raises(ValueError, match=r"observation of size 89, but robot tri_right .* needs 78"):
        _policy(tri, "residual", tmp_path)
    act = _policy(inspire, "residual", tmp_path)  # its own hand: accepted
    obs, _ = inspire.reset(seed=0)
    assert act(obs).shape == inspire.action_space.shape


def test_the_summary_names_the_robot_and_its_sizes(control_cfg, quick_config):
    task = box_task(control_cfg, seconds=1.0, robot="tri_right")
    cfg = quick_config.evaluate.model_copy(update={"trials": 1, "n_envs": 1})
    _, summary = evaluate_variants(task, control_cfg, cfg, {"replay": None}, seed=0)
    s = summary["replay"]
    assert (s["robot"], s["observation_size"], s["action_size"]) == ("tri_right", 78, 10)
    assert (observation_size(task.robot), action_size(task.robot, control_cfg)) == (78, 10)
    assert s["trials"] == 1 and 0.0 <= s["success_rate"] <= 1.0
