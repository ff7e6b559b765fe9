"""The residual policy improves on anchor replay on a small task, within the quick profile's
training budget, with a fixed seed; training and evaluation are reproducible."""

import numpy as np
import pandas as pd

from gen2real.config import load_config
from gen2real.control.evaluate import run_trials, summarize
from gen2real.control.synthetic import box_task
from gen2real.control.train import VALIDATION_SEED, train_policy


def test_residual_policy_improves_on_anchor_replay(tmp_path):
    cfg = load_config("quick")
    task = box_task(cfg.control, kind="push")  # replaying the anchor pushes the box 2.5 cm short
    metrics = train_policy(task, cfg.control, cfg.policy, seed=0, out_dir=tmp_path)
    assert metrics["timesteps"] >= cfg.policy.total_timesteps and (tmp_path / "learning_curve.png").exists()
    replay = run_trials(task, cfg.control, "replay", None, 4, seed=7, n_envs=1)
    residual = run_trials(task, cfg.control, "residual", tmp_path, 4, seed=7, n_envs=1)
    assert np.allclose(replay[["dx", "dy", "yaw_deg"]], residual[["dx", "dy", "yaw_deg"]])  # the same trials
    r, p = summarize(replay, cfg.control.success), summarize(residual, cfg.control.success)
    # the learned residual turns failed trials into successes: the object follows its reference
    assert p["success_rate"] >= r["success_rate"] + 0.5, (p, r)
    assert p["mean_translation_m_mean"] < 0.9 * r["mean_translation_m_mean"], (p, r)
    assert p["max_translation_m_mean"] < r["max_translation_m_mean"] - 0.004, (p, r)

    # the kept checkpoint is the validation's best, and its saved normalization reproduces it
    val = pd.read_csv(tmp_path / "validation.csv")
    assert val["timesteps"].iloc[0] == 0 and val["timesteps"].iloc[-1] == metrics["timesteps"]
    assert len(val) == metrics["validations"] >= 3
    assert metrics["kept_validation_success"] == val["success"].max()
    kept_row = val[val["timesteps"] == metrics["kept_at_timesteps"]].iloc[0]
    again = run_trials(task, cfg.control, "residual", tmp_path, cfg.policy.validation_trials, n_envs=1,
                       seed=0 + VALIDATION_SEED)  # fmt: skip
    assert again["success"].mean() == kept_row["success"]
    assert np.isclose(again["max_translation_m"].mean(), kept_row["max_translation_m"], atol=1e-6)


def test_validation_keeps_the_anchor_when_training_only_makes_it_worse(tmp_path):
    """Too large a learning rate, no KL stop: the updates move the policy's mean far from 0 and
    every later checkpoint validates worse; the kept one is the untrained policy (the anchor
    with a ~0 residual), not the last."""
    cfg = load_config("quick")
    task = box_task(cfg.control, kind="push")
    bad = {"total_timesteps": 2048, "validation_every": 1024, "learning_rate": 0.05, "learning_rate_final": None,
           "target_kl": None, "log_std_init": 0.0}  # fmt: skip
    bad = cfg.policy.model_copy(update=bad)
    metrics = train_policy(task, cfg.control, bad, seed=0, out_dir=tmp_path)
    val = pd.read_csv(tmp_path / "validation.csv")
    assert metrics["kept_at_timesteps"] == 0 and metrics["kept"] == "best"
    assert val["max_translation_m"].iloc[0] < val["max_translation_m"].iloc[1:].min()
