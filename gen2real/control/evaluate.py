"""Stage 8: randomized trials of a variant under the paper's success criteria.

Variants: ``residual`` (the trained residual policy), ``absolute`` (the paper's "No Residual"
policy) and ``replay`` (the anchor replayed, no policy). Trial ``i`` of worker ``w`` draws its
initial object pose from the worker's generator seeded ``seed + w``; each worker runs
``ceil(trials / n_envs)`` trials and the first ``trials`` are kept, so a report is reproducible
for a given seed and worker count. Trials run to the end (no early termination), so every
criterion's worst step is measured.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pandas as pd

from gen2real import threads
from gen2real.config.schema import ControlConfig, EvaluateConfig, SuccessConfig
from gen2real.control.env import GraspEnv, GraspTask, action_size, observation_size
from gen2real.procs import worker_start

CRITERIA = {
    "rotation": ("max_rotation_deg", "rotation_deg"),
    "translation": ("max_translation_m", "translation_m"),
    "joint_position": ("max_joint_position_m", "joint_position_m"),
    "fingertip_position": ("max_fingertip_position_m", "fingertip_position_m"),
}


def _policy(env: GraspEnv, mode: str, policy_dir):
    """``obs → action`` for ``mode``: zeros for anchor replay, else the saved policy."""
    if mode == "replay":
        zero = np.zeros(env.action_space.shape)
        return lambda obs: zero
    from gen2real.control.train import act_fn, load_policy

    model, normalization = load_policy(Path(policy_dir))
    for what, theirs, ours in (("observation", model.observation_space, env.observation_space),
                               ("action", model.action_space, env.action_space)):  # fmt: skip
        if theirs.shape != ours.shape:
            raise ValueError(
                f"the {mode} policy in {policy_dir} has a {what} of size {theirs.shape[0]}, but robot "
                f"{env.task.robot.name} with control.action_space={env.cfg.action_space} needs {ours.shape[0]}: "
                "it was trained for another hand or action space; train it again for this one"
            )
    act = act_fn(model, normalization)
    return lambda obs: act(obs[None])[0]


def _worker_trials(task, control, mode, policy_dir, seed, n_trials, rank, queue=None):
    env = GraspEnv(task, control, mode=mode, seed=seed)
    act = _policy(env, mode, policy_dir)
    rows = []
    for i in range(n_trials):
        obs, info = env.reset(seed=seed if i == 0 else None)
        motion = info["motion"]
        while True:
            obs, _, term, trunc, info = env.step(act(obs))
            if term or trunc:
                break
        rows.append({"worker": rank, "trial": i, "dx": motion[0], "dy": motion[1],
                     "yaw_deg": math.degrees(motion[2]), "diverged": bool(info.get("diverged", False)),
                     **info.get("trial", {"success": False})})  # fmt: skip
        if queue is not None:
            queue.put(1)
    return rows


def _run(args):
    return _worker_trials(*args)


def _start_worker(owner_pid: int, workers: int) -> None:
    """A trial worker's start: it ignores Ctrl-C and dies with its owner (gen2real.procs), and
    takes its share of the owner's threads (gen2real.threads)."""
    worker_start(owner_pid)
    threads.start_worker(workers)


def run_trials(task: GraspTask, control: ControlConfig, mode: str, policy_dir: Path | None, trials: int,
               seed: int, n_envs: int = 2, progress=None) -> pd.DataFrame:  # fmt: skip
    """One row per trial: the motion, success, and each criterion's worst and mean error."""
    import multiprocessing as mp

    control = control.model_copy(update={"terminate_on_failure": False})
    per = math.ceil(trials / n_envs)
    jobs = [(task, control, mode, str(policy_dir) if policy_dir else None, seed + w, per, w) for w in range(n_envs)]
    if n_envs == 1:
        rows = _worker_trials(*jobs[0])
    else:
        # workers ignore Ctrl-C (this process ends them), die with this process and share its threads
        with mp.get_context("spawn").Pool(n_envs, initializer=_start_worker, initargs=(os.getpid(), n_envs)) as pool:
            res = pool.map_async(_run, jobs)
            while not res.ready():
                res.wait(2.0)
                if progress is not None:
                    progress(None)
            rows = [r for part in res.get() for r in part]
    df = pd.DataFrame(rows).sort_values(["trial", "worker"]).head(trials).reset_index(drop=True)
    df.insert(0, "variant", mode)
    return df


def summarize(df: pd.DataFrame, cfg: SuccessConfig) -> dict:
    """Success rate, each criterion's pass rate (its worst step under the threshold) and the
    mean of each criterion's worst-step and mean error."""
    out = {"trials": len(df), "success_rate": round(float(df["success"].mean()), 4)}
    for name, (col, thr) in CRITERIA.items():
        limit = getattr(cfg, thr)
        out[f"pass_{name}"] = round(float((df[col] < limit).mean()), 4)
        out[f"{col}_mean"] = round(float(df[col].mean()), 5)
        out[f"mean_{thr}_mean"] = round(float(df[f"mean_{thr}"].mean()), 5)
    out["diverged"] = int(df["diverged"].sum())
    return out


def record_rollout(task: GraspTask, control: ControlConfig, mode: str, policy_dir: Path | None, seed: int) -> dict:
    """One trial with every step's hand joints, wrist and object poses and fingertip forces."""
    control = control.model_copy(update={"terminate_on_failure": False})
    env = GraspEnv(task, control, mode=mode, seed=seed)
    act = _policy(env, mode, policy_dir)
    obs, info = env.reset(seed=seed)
    steps = []
    while True:
        obs, r, term, trunc, info = env.step(act(obs))
        s = env.state()
        k = env._t
        steps.append({"q": s["q"], "T_wrist": s["T_wrist"], "T_object": s["T_object"], "tip_forces": s["tip_forces"],
                      "T_object_ref": env._ep.T_world_object[k], "T_wrist_ref": env._ep.T_world_wrist[k],
                      "reward": r})  # fmt: skip
        if term or trunc:
            break
    return {"mode": mode, "seed": seed, "motion": info.get("trial"), "dt": env.reference.dt, "steps": steps,
            "joint_names": tuple(task.robot.joints), "tip_names": tuple(task.robot.fingertips),
            "success": bool(info.get("is_success", False))}  # fmt: skip


def evaluate_variants(task, control: ControlConfig, cfg: EvaluateConfig, policies: dict[str, Path | None],
                      seed: int, progress=None) -> tuple[pd.DataFrame, dict]:  # fmt: skip
    """All ``policies`` (variant → policy folder; ``replay`` needs none) on the same trials.
    Each variant's summary also says what it acted on: the robot's name and the observation
    and action sizes of its environment."""
    frames, summary = [], {}
    sizes = {"robot": task.robot.name, "observation_size": observation_size(task.robot),
             "action_size": action_size(task.robot, control)}  # fmt: skip
    for variant, folder in policies.items():
        df = run_trials(task, control, variant, folder, cfg.trials, seed + cfg.seed_offset, cfg.n_envs, progress)
        frames.append(df)
        summary[variant] = {**summarize(df, control.success), **sizes}
    return pd.concat(frames, ignore_index=True), summary
