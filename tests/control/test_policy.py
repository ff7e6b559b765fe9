"""The residual policy improves on anchor replay on a small task, within the quick profile's
training budget, with a fixed seed; training and evaluation are reproducible."""

import numpy as np

from gen2real.config import load_config
from gen2real.control.evaluate import run_trials, summarize
from gen2real.control.synthetic import box_task
from gen2real.control.train import train_policy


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
