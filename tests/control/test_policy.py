"""The residual policy improves on anchor replay on a small task, within the quick profile's
training budget, with a fixed seed; training and evaluation are reproducible."""

import numpy as np
import pandas as pd

from gen2real.config import load_config
from gen2real.config.schema import RandomizeConfig
from gen2real.control.evaluate import run_trials, summarize
from gen2real.control.synthetic import box_task
from gen2real.control.train import VALIDATION_SEED, train_policy


def test_residual_policy_improves_on_anchor_replay(tmp_path):
    """What PPO learns here depends on the CPU's floating-point code path (MKL, ATen kernels) as much
    as on the seed, so the margins are set below the spread measured over six runs (seed 0 with four
    code paths: native, ATEN_CPU_CAPABILITY=default, MKL_CBWR=COMPATIBLE and SSE4_2; seeds 1, 2
    native), on 16 evaluation trials: success 0 -> 0.50-0.88, mean translation error x0.81-0.94,
    mean worst-step translation error 2.0-7.1 mm lower, the kept checkpoint's validation success
    0.50-1.0 (the anchor's 0). On 4 trials, as before, sampling alone moved the success rate
    between 0.25 and 1.0 and one run's translation errors did not drop at all."""
    cfg = load_config("quick")
    # in the nominal world (no calibration error), where the margins below were measured
    cfg = cfg.model_copy(update={"control": cfg.control.model_copy(update={"randomize": RandomizeConfig.none()})})
    task = box_task(cfg.control, kind="push")  # replaying the anchor pushes the box 2.5 cm short
    metrics = train_policy(task, cfg.control, cfg.policy, seed=0, out_dir=tmp_path)
    assert metrics["timesteps"] >= cfg.policy.total_timesteps and (tmp_path / "learning_curve.png").exists()
    replay = run_trials(task, cfg.control, "replay", None, 16, seed=7, n_envs=1)
    residual = run_trials(task, cfg.control, "residual", tmp_path, 16, seed=7, n_envs=1)
    assert np.allclose(replay[["dx", "dy", "yaw_deg"]], residual[["dx", "dy", "yaw_deg"]])  # the same trials
    r, p = summarize(replay, cfg.control.success), summarize(residual, cfg.control.success)
    # the learned residual turns failed trials into successes: the object follows its reference
    assert r["success_rate"] == 0.0 and p["success_rate"] >= 0.25, (p, r)
    assert p["mean_translation_m_mean"] < 0.97 * r["mean_translation_m_mean"], (p, r)
    assert p["max_translation_m_mean"] < r["max_translation_m_mean"] - 0.001, (p, r)

    # the kept checkpoint is the validation's best, and its saved normalization reproduces it
    val = pd.read_csv(tmp_path / "validation.csv")
    assert val["timesteps"].iloc[0] == 0 and val["timesteps"].iloc[-1] == metrics["timesteps"]
    assert len(val) == metrics["validations"] >= 3
    assert metrics["kept_validation_success"] == val["success"].max() >= val["success"].iloc[0] + 0.25
    kept_row = val[val["timesteps"] == metrics["kept_at_timesteps"]].iloc[0]
    again = run_trials(task, cfg.control, "residual", tmp_path, cfg.policy.validation_trials, n_envs=1,
                       seed=0 + VALIDATION_SEED)  # fmt: skip
    assert again["success"].mean() == kept_row["success"]
    assert np.isclose(again["max_translation_m"].mean(), kept_row["max_translation_m"], atol=1e-6)


def test_validation_keeps_the_anchor_when_training_only_makes_it_worse(tmp_path):
    """The hover task: the hand sways high above a box whose reference is to stay put, so the anchor
    (replay with a zero residual) meets every success criterion on every validation trial.
    Too large a learning rate with no KL stop drives the policy's mean onto the action bounds, and
    residual scales 5x the profile's put a saturated residual's hand far outside the fingertip and joint
    criteria (6 and 8 cm): every later checkpoint validates worse, and the kept one is the untrained
    policy, not the last.

    Measured (seeds 0-3, each with three floating-point code paths: native, ATEN_CPU_CAPABILITY=default,
    MKL_CBWR=COMPATIBLE): the anchor 1.0 every time, each of the 36 later checkpoints 0.0. On the push
    task, where the anchor fails every trial, the checkpoint after 1024 steps validated at 0.0, 0.06 or
    0.31 by code path alone (seed 0): whether it beat the anchor depended on the machine's MKL / ATen
    kernels, not on the code."""
    cfg = load_config("quick")
    control = cfg.control.model_copy(update={"residual_wrist_pos": 0.10, "residual_wrist_rot": 0.75,
                                             "residual_joints": 1.5})  # fmt: skip
    task = box_task(control, kind="hover")
    bad = {"total_timesteps": 2048, "validation_every": 1024, "validation_trials": 8, "learning_rate": 0.05,
           "learning_rate_final": None, "target_kl": None, "log_std_init": 0.0}  # fmt: skip
    bad = cfg.policy.model_copy(update=bad)
    metrics = train_policy(task, control, bad, seed=0, out_dir=tmp_path)
    val = pd.read_csv(tmp_path / "validation.csv")
    assert val["timesteps"].iloc[0] == 0 and val["timesteps"].iloc[-1] == metrics["timesteps"] and len(val) >= 3
    assert metrics["kept_at_timesteps"] == 0 and metrics["kept"] == "best"
    # a margin no measured run came near: the anchor succeeds in every trial, no later checkpoint in most
    assert val["success"].iloc[0] == 1.0 and val["success"].iloc[1:].max() <= 0.5, val
    assert metrics["kept_validation_success"] == 1.0
    # the kept untrained policy is anchor replay exactly: a zero residual, not SB3's ~0.01 initial one
    from gen2real.control.train import load_policy

    kept, _ = load_policy(tmp_path)
    o = np.random.default_rng(1).normal(size=(16, kept.observation_space.shape[0])).astype(np.float32)
    assert np.array_equal(kept.predict(o, deterministic=True)[0], np.zeros((16, kept.action_space.shape[0])))
    # the saved policy and normalization are that checkpoint's: they reproduce its validation
    again = run_trials(task, control, "residual", tmp_path, bad.validation_trials, seed=0 + VALIDATION_SEED, n_envs=1)
    assert again["success"].mean() == 1.0
    assert np.isclose(again["max_translation_m"].mean(), val["max_translation_m"].iloc[0], atol=1e-6)


def _line_env():
    """A one-step environment (5 random observations, 3 actions): PPO's own machinery, no grasping."""
    import gymnasium as gym

    class Line(gym.Env):
        observation_space = gym.spaces.Box(-10.0, 10.0, (5,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return self.np_random.normal(size=5).astype(np.float32), {}

        def step(self, a):
            return np.zeros(5, np.float32), 0.0, False, True, {}

    return Line


def test_zero_residual_is_exactly_anchor_replay_and_training_keeps_its_own_init():
    """``zero_residual``: the deterministic action is exactly 0 on any observation (SB3's own
    initialization gives ~0.01, which broke the cracker box's anchor), and the model is restored on
    exit: training starts from SB3's initialization."""
    from stable_baselines3.common.env_util import make_vec_env

    from gen2real.config.schema import PolicyConfig
    from gen2real.control.train import make_ppo, zero_residual

    obs = np.random.default_rng(0).normal(size=(32, 5)).astype(np.float32) * 3.0
    model = make_ppo(make_vec_env(_line_env(), n_envs=1, seed=0), PolicyConfig(n_steps=64, batch_size=32), seed=0)
    own = model.predict(obs, deterministic=True)[0]
    assert np.abs(own).max() > 0.0
    with zero_residual(model):
        assert np.array_equal(model.predict(obs, deterministic=True)[0], np.zeros((32, 3), np.float32))
    assert np.array_equal(model.predict(obs, deterministic=True)[0], own)


def test_training_leaves_no_folder_in_the_temp_dir(tmp_path, monkeypatch):
    """SB3's default logger creates an empty ``SB3-<date>`` folder in the temp dir at every ``learn``;
    ``make_ppo`` gives the model a logger that writes nowhere, so a run leaves none behind."""
    import tempfile

    from stable_baselines3.common.env_util import make_vec_env

    from gen2real.config.schema import PolicyConfig
    from gen2real.control.train import make_ppo

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    cfg = PolicyConfig(n_steps=32, batch_size=16, n_epochs=1)
    model = make_ppo(make_vec_env(_line_env(), n_envs=1, seed=0), cfg, seed=0)
    model.learn(total_timesteps=64)
    assert model.num_timesteps >= 64
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith("SB3-")] == []


def test_an_interrupted_step_does_not_hang_the_close_and_no_worker_outlives_it():
    """Ctrl-C inside SubprocVecEnv.step_wait, after one worker's result was taken: SB3's close would
    wait for that result again, forever (the run never ends). close_vec_env(interrupted) ends the workers."""
    import threading

    from gen2real.control.train import close_vec_env, make_vec_env

    control = load_config("quick").control.model_copy(update={"randomize": RandomizeConfig.none()})
    vec = make_vec_env(box_task(control), control, "replay", 2, 0, "subproc")
    try:
        vec.reset()
        vec.step_async(np.zeros((2, vec.action_space.shape[0]), dtype=np.float32))
        vec.remotes[0].recv()  # step_wait got this far when the KeyboardInterrupt came
        assert vec.waiting
        closer = threading.Thread(target=close_vec_env, args=(vec, True), daemon=True)
        closer.start()
        closer.join(timeout=20.0)
        assert not closer.is_alive(), "the interrupted close hangs"
        assert not any(p.is_alive() for p in vec.processes)
    finally:
        for p in vec.processes:
            if p.is_alive():
                p.kill()
