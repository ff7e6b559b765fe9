"""``gen2real bench --only rollout``: the arm's servo step against the UR's 2 ms period at 500 Hz.

* The bare step (gen2real/robot/arm_ik.py): differential IK of the UR5e's flange with mink, one
  step per period, along a 10 cm circle at 16 cm/s.
* The sim twin's closed loop (gen2real/rollout/twin.py) on the synthetic box task: per servo cycle
  the IK + safety step (what the real controller runs each period) and the whole cycle with the
  twin's physics step; per policy step the time from the observation to the first command (the
  policy's inference, the hand command with its register reads, the first IK + safety step).
"""

from __future__ import annotations

import math
import time

import numpy as np


def bench_rollout(steps: int = 2000) -> dict:
    """p50 / p99 / max of one IK step (ms) over ``steps`` servo periods, and the tracking error."""
    import mujoco

    from gen2real.robot import ur5e
    from gen2real.robot.arm_ik import ArmIK, pose_error

    ik = ArmIK(mujoco.MjModel.from_xml_string(ur5e.arm_only_model()))
    q = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
    T0 = ik.flange(q)
    times, errors = [], []
    for k in range(steps):
        s = k / ur5e.SERVO_HZ
        T = T0.copy()
        T[:3, 3] += [0.1 * math.cos(math.pi * s) - 0.1, 0.1 * math.sin(math.pi * s), 0.0]
        t0 = time.perf_counter()
        q = ik.step(q, T)
        times.append(time.perf_counter() - t0)
        errors.append(pose_error(ik.flange(q), T)[0])
    ms = np.array(times[50:]) * 1e3  # past the first steps' warm-up
    period_ms = 1e3 / ur5e.SERVO_HZ
    p99 = float(np.percentile(ms, 99))
    return {"steps": steps, "p50_ms": float(np.percentile(ms, 50)), "p99_ms": p99, "max_ms": float(ms.max()),
            "period_ms": period_ms, "p99_vs_period": p99 / period_ms,
            "max_error_mm": float(max(errors[100:]) * 1e3)}  # fmt: skip


def bench_twin_loop(trials: int = 3, mode: str = "residual") -> dict:
    """The twin's loop timing over ``trials`` trials of the box task with a randomly initialised
    residual PPO policy acting (its network's cost, not its skill, is measured)."""
    from gen2real.config import load_config
    from gen2real.control.synthetic import box_task
    from gen2real.rollout.loop import timing_summary
    from gen2real.rollout.twin import TwinEnv

    cfg = load_config("quick")
    control = cfg.control.model_copy(update={"terminate_on_failure": False})
    task = box_task(control, robot="inspire_right")
    env = TwinEnv(task, control, cfg.rollout, mode=mode, seed=0)
    act = _random_policy(env)
    stops = 0
    t0 = time.perf_counter()
    for i in range(trials):
        obs, _ = env.reset(seed=i)
        while True:
            obs, _, term, trunc, info = env.step(act(obs))
            if term or trunc:
                break
        stops += bool(info["trial"]["safety_rule"])
    wall = time.perf_counter() - t0
    env.close()
    t = env.timing
    out = timing_summary({"cycle": t.cycle[50:], "ik_safety": t.ik_safety[50:], "obs_to_command": t.obs_to_command})
    sim_s = len(t.cycle) / 500.0
    return {**out, "trials": trials, "cycles": len(t.cycle), "policy_steps": len(t.obs_to_command),
            "safety_stops": stops, "wall_s": wall, "simulated_s": sim_s, "realtime_factor": sim_s / wall}  # fmt: skip


def _random_policy(env):
    """obs -> action of an untrained SB3 PPO MLP of the project's size (its inference cost)."""
    import torch
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", env, policy_kwargs={"net_arch": [256, 256]}, device="cpu", seed=0)
    torch.set_grad_enabled(False)

    def act(obs):
        a, _ = model.predict(obs, deterministic=True)
        return 0.05 * a  # small residuals: the arm stays in its limits

    return act
