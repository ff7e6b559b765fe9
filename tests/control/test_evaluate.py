"""Evaluation refuses a policy trained for another hand, naming both sizes; its summary says
what each variant acted on."""

import numpy as np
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


def test_the_same_training_saves_the_same_policy_file_and_it_loads(control_cfg, tmp_path):
    """A policy's artifact id is its file's hash: SB3's own save stamps times and memory addresses."""
    import hashlib
    import time

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from gen2real.control.train import NORMALIZATION_FILE, POLICY_FILE, save_policy

    task = box_task(control_cfg, seconds=0.5)
    digests = []
    for k in range(2):
        env = GraspEnv(task, control_cfg, seed=0)
        vec = VecNormalize(DummyVecEnv([lambda env=env: env]))
        model = PPO("MlpPolicy", vec, n_steps=16, batch_size=8, n_epochs=1, seed=0, device="cpu")
        model.learn(total_timesteps=16)
        model.ep_info_buffer.extend([{"r": 1.0, "l": 16, "t": time.time()}])  # a Monitor's episode: its wall time
        out = tmp_path / str(k)
        out.mkdir()
        save_policy(model, out / POLICY_FILE)
        vec.save(str(out / NORMALIZATION_FILE))
        digests.append(hashlib.sha256((out / POLICY_FILE).read_bytes()).hexdigest())
        time.sleep(2.1)  # past the zip format's 2 s time stamp resolution
    assert digests[0] == digests[1]
    act = _policy(GraspEnv(task, control_cfg, seed=0), "residual", tmp_path / "0")  # it loads and acts
    obs, _ = GraspEnv(task, control_cfg, seed=0).reset(seed=0)
    assert np.isfinite(act(obs)).all()


def test_each_strength_is_evaluated_on_the_same_trials(control_cfg, quick_config):
    """``evaluate.strengths``: each variant at none / default / strong on the same object poses; the
    summary's rate is default's, with every strength's beside it; default is required."""
    from gen2real.config.schema import EvaluateConfig

    task = box_task(control_cfg, seconds=1.0)
    cfg = quick_config.evaluate.model_copy(update={"trials": 3, "n_envs": 1, "strengths": ("none", "default", "strong"),
                                                   "strength_trials": 2})  # fmt: skip
    df, summary = evaluate_variants(task, control_cfg, cfg, {"replay": None}, seed=0)
    assert df.groupby("strength").size().to_dict() == {"default": 3, "none": 2, "strong": 2}
    poses = df.set_index(["strength", "trial"])[["dx", "dy", "yaw_deg"]]
    assert np.allclose(poses.loc["none"].values, poses.loc["strong"].values)  # the same trials
    assert np.allclose(poses.loc["none"].values, poses.loc["default"].values[:2])
    assert (df[df.strength == "none"]["physics_friction_scale"] == 1.0).all()
    assert df[df.strength == "strong"]["physics_mass_scale"].std() > 0.0
    s = summary["replay"]
    assert s["success_rate"] == s["success_rate@default"] and s["trials@none"] == 2 and s["trials@default"] == 3
    with pytest.raises(ValueError, match="must include default"):
        EvaluateConfig(strengths=("none", "strong"))


def test_trials_count_the_fingertip_contacts_on_the_strategys_part(control_cfg, quick_config):
    """With a part, every trial counts its fingertips' contacts with the object and how many fall on
    the part (object frame): the whole object holds all of them, a box beside it none."""
    from dataclasses import replace

    from gen2real.demo.language import PartRegion

    task = box_task(control_cfg, kind="push")  # the fingertips push the box along
    cfg = quick_config.evaluate.model_copy(update={"trials": 4, "n_envs": 1, "strengths": ("default",)})
    rates = {}
    for name, part in (("whole", PartRegion("body")), ("beside", PartRegion("far", (1.0, 1.0, 1.0), (1.1, 1.1, 1.1)))):
        df, summary = evaluate_variants(replace(task, part=part), control_cfg, cfg, {"replay": None}, seed=0)
        assert df["tip_contacts"].sum() > 0  # the push touches the box (where the trial puts it in reach)
        rates[name] = summary["replay"]["contact_on_part"]
    assert rates == {"whole": 1.0, "beside": 0.0}
    env = GraspEnv(task, control_cfg, mode="replay", seed=0)
    env.reset(seed=0)
    assert env.tip_contact_points(env.state()["T_object"]).shape[1] == 3
