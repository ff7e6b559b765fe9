"""Control benchmark: environment steps per second against bare ``mj_step`` calls on the same
model (the ratio is the environment's own overhead: observation, contacts, reward, criteria),
and PPO environment steps per second with 1 and 2 worker processes."""

from __future__ import annotations

import time

import mujoco
import numpy as np


def bench_control(steps: int = 300, ppo_steps: int = 8192) -> dict:
    from gen2real.config import load_config
    from gen2real.control.env import GraspEnv
    from gen2real.control.synthetic import box_task
    from gen2real.control.train import train_policy

    cfg = load_config("default")
    control = cfg.control.model_copy(update={"terminate_on_failure": False})
    task = box_task(control, seconds=30.0)
    env = GraspEnv(task, control, mode="residual", seed=0)
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape)
    for _ in range(5):
        env.step(a)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(a)
    env_s = time.perf_counter() - t0
    m, d = env.model, env.data
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d, nstep=env.n_sub)
    bare_s = time.perf_counter() - t0
    out = {"substeps": env.n_sub, "env_steps_per_s": steps / env_s, "bare_steps_per_s": steps / bare_s,
           "physics_steps_per_s": steps * env.n_sub / bare_s}  # fmt: skip
    out["overhead_ratio"] = out["bare_steps_per_s"] / out["env_steps_per_s"]
    import tempfile
    from pathlib import Path

    for n in (1, 2):
        pc = cfg.policy.model_copy(update={"total_timesteps": ppo_steps, "n_envs": n, "n_steps": ppo_steps // (2 * n)})
        with tempfile.TemporaryDirectory() as tmp:
            r = train_policy(task, control, pc, 0, Path(tmp))
        out[f"ppo_{n}_workers_steps_per_s"] = r["env_steps_per_s"]
    out["ppo_2_vs_1"] = out["ppo_2_workers_steps_per_s"] / out["ppo_1_workers_steps_per_s"]
    return out
