"""Control benchmark: environment steps per second against bare ``mj_step`` calls on the same
model (the ratio is the environment's own overhead: observation, contacts, reward, criteria),
and PPO environment steps per second with 1 and 2 worker processes."""

from __future__ import annotations

import time

import mujoco
import numpy as np


def _env_vs_bare(env, steps: int) -> tuple[float, float]:
    """Seconds for ``steps`` environment steps of anchor replay (zero residual), and for the
    same episodes replayed as bare ``mj_step`` calls with the same controls (resets untimed)."""
    m, d = env.model, env.data
    a = np.zeros(env.action_space.shape)
    env_s = bare_s = 0.0
    n = 0
    while n < steps:
        env.reset(seed=n)
        t0, k, done = time.perf_counter(), 0, False
        while not done and n < steps:
            _, _, term, trunc, _ = env.step(a)
            done, n, k = term or trunc, n + 1, k + 1
        env_s += time.perf_counter() - t0
        env.reset(seed=n - k)
        controls = [env.targets(a, min(j + 1, env._ep.steps - 1)) for j in range(k)]
        t0 = time.perf_counter()
        for w, h in controls:
            d.ctrl[env.gm.wrist_act] = w
            d.ctrl[env.gm.hand_act] = h
            mujoco.mj_step(m, d, nstep=env.n_sub)
        bare_s += time.perf_counter() - t0
    return env_s, bare_s


def bench_control(steps: int = 300, ppo_steps: int = 8192) -> dict:
    """Two worlds: the hand hovering over a box (no contact) and the closed anchor lifting a
    can (contact-rich, the noslip solver working); PPO throughput on the first."""
    from gen2real.config import load_config
    from gen2real.control import with_closure
    from gen2real.control.env import GraspEnv
    from gen2real.control.synthetic import box_task, can_task
    from gen2real.control.train import train_policy

    cfg = load_config("default")
    control = cfg.control.model_copy(update={"terminate_on_failure": False})
    task = box_task(control, seconds=30.0)
    out: dict = {}
    for name, t in (("hover", task), ("grasp", with_closure(can_task(control), control))):
        env = GraspEnv(t, control, mode="residual", seed=0)
        env_s, bare_s = _env_vs_bare(env, steps)
        out[name] = {"env_steps_per_s": steps / env_s, "bare_steps_per_s": steps / bare_s,
                     "overhead_ratio": env_s / bare_s}  # fmt: skip
        out["substeps"] = env.n_sub
    out.update(out["hover"])  # the headline figures
    import tempfile
    from pathlib import Path

    for n in (1, 2):
        pc = cfg.policy.model_copy(update={"total_timesteps": ppo_steps, "n_envs": n, "n_steps": ppo_steps // (2 * n)})
        with tempfile.TemporaryDirectory() as tmp:
            r = train_policy(task, control, pc, 0, Path(tmp))
        out[f"ppo_{n}_workers_steps_per_s"] = r["env_steps_per_s"]
    out["ppo_2_vs_1"] = out["ppo_2_workers_steps_per_s"] / out["ppo_1_workers_steps_per_s"]
    return out
