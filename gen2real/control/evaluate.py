"""Stage 8: randomized trials of a variant under the paper's success criteria.

Variants: ``residual`` (the trained residual policy), ``absolute`` (the paper's "No Residual"
policy) and ``replay`` (the anchor replayed, no policy). A variant's trials are split into
``n_envs`` chunks: trial ``i`` of chunk ``w`` draws its initial object pose from the chunk's
generator seeded ``seed + w``; each chunk runs ``ceil(trials / n_envs)`` trials and the first
``trials`` are kept, so a report is reproducible for a given seed and chunk count, whatever runs
the chunks (this process, a pool, or Dask workers: tasks/evaluate.py). Trials run to the end
(no early termination), so every criterion's worst step is measured.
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


def trial_rows(env, act, seed: int, n_trials: int, rank: int, queue=None, extra=None) -> list[dict]:
    """``n_trials`` trials of ``env`` (a :class:`GraspEnv` or one built on it) acted on by
    ``act``, the first from ``seed``: one row each (the motion, the trial's summary, and what
    ``extra(env)`` adds)."""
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
                     **info.get("trial", {"success": False}), **(extra(env) if extra else {})})  # fmt: skip
        if queue is not None:
            queue.put(1)
    return rows


def _worker_trials(task, control, mode, policy_dir, seed, n_trials, rank, queue=None):
    env = GraspEnv(task, control, mode=mode, seed=seed)
    return trial_rows(env, _policy(env, mode, policy_dir), seed, n_trials, rank, queue)


def run_chunk(job: tuple) -> list[dict]:
    """The rows of one chunk of trials (a job of :func:`trial_chunks`), in this process."""
    return _worker_trials(*job)


def _start_worker(owner_pid: int, workers: int) -> None:
    """A trial worker's start: it ignores Ctrl-C and dies with its owner (gen2real.procs), and
    takes its share of the owner's threads (gen2real.threads)."""
    worker_start(owner_pid)
    threads.start_worker(workers)


def trial_chunks(task: GraspTask, control: ControlConfig, mode: str, policy_dir: Path | None, trials: int,
                 seed: int, chunks: int) -> list[tuple]:  # fmt: skip
    """The jobs of ``trials`` trials of ``mode`` split into ``chunks``: chunk ``w`` runs
    ``ceil(trials / chunks)`` trials from the generator seeded ``seed + w``. Each job is picklable
    (a pool or a Dask worker runs it with :func:`run_chunk`)."""
    control = control.model_copy(update={"terminate_on_failure": False})
    per = math.ceil(trials / chunks)
    return [(task, control, mode, str(policy_dir) if policy_dir else None, seed + w, per, w) for w in range(chunks)]


def pool_map(jobs: list[tuple], workers: int, progress=None, run=run_chunk) -> list[list[dict]]:
    """``run`` (default :func:`run_chunk`; a module-level function) of every job, in this process
    (one worker or one job) or in a spawned pool of ``workers`` processes that ignore Ctrl-C (this
    process ends them), die with this process and share its threads; ``progress(None)`` every 2 s
    while they run."""
    import multiprocessing as mp

    if workers <= 1 or len(jobs) <= 1:
        return [run(j) for j in jobs]
    n = min(workers, len(jobs))
    with mp.get_context("spawn").Pool(n, initializer=_start_worker, initargs=(os.getpid(), n)) as pool:
        res = pool.map_async(run, jobs, chunksize=1)
        while not res.ready():
            res.wait(2.0)
            if progress is not None:
                progress(None)
        return res.get()


def trials_frame(parts: list[list[dict]], trials: int, mode: str) -> pd.DataFrame:
    """The first ``trials`` rows of a variant's chunks, in trial order, with its name."""
    rows = [r for part in parts for r in part]
    df = pd.DataFrame(rows).sort_values(["trial", "worker"]).head(trials).reset_index(drop=True)
    df.insert(0, "variant", mode)
    return df


def run_trials(task: GraspTask, control: ControlConfig, mode: str, policy_dir: Path | None, trials: int,
               seed: int, n_envs: int = 2, progress=None) -> pd.DataFrame:  # fmt: skip
    """One row per trial: the motion, success, and each criterion's worst and mean error."""
    jobs = trial_chunks(task, control, mode, policy_dir, trials, seed, n_envs)
    return trials_frame(pool_map(jobs, n_envs, progress), trials, mode)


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
    if "tip_contacts" in df:  # where the fingertips touched: the share of their contacts on the strategy's part
        n = int(df["tip_contacts"].sum())
        out["contact_on_part"] = round(float(df["tip_contacts_on_part"].sum()) / n, 4) if n else None
        ok = df[df["success"]]
        m = int(ok["tip_contacts"].sum())
        out["contact_on_part_successes"] = round(float(ok["tip_contacts_on_part"].sum()) / m, 4) if m else None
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
                      seed: int, progress=None, map_chunks=None) -> tuple[pd.DataFrame, dict]:  # fmt: skip
    """All ``policies`` (variant → policy folder; ``replay`` needs none) on the same trials, at each
    of ``cfg.strengths`` of ``control.randomize``.

    Every chunk (``cfg.n_envs`` per variant and strength) is run together by ``map_chunks(jobs) →
    rows per job`` (default :func:`pool_map` over ``cfg.n_envs`` processes); the rows, hence the
    report, do not depend on what ran them. A trial's object pose is the same at every strength
    (the physics is drawn after it). Each variant's summary is its ``default`` strength's, with
    ``success_rate@<strength>`` and ``trials@<strength>`` for every strength, and says what it
    acted on: the robot's name and the observation and action sizes of its environment. The frame
    has a ``strength`` column."""
    sizes = {"robot": task.robot.name, "observation_size": observation_size(task.robot),
             "action_size": action_size(task.robot, control)}  # fmt: skip
    jobs = {}
    for strength in cfg.strengths:
        c = control.model_copy(update={"randomize": control.randomize.strength(strength)})
        n = cfg.trials if strength == "default" else (cfg.strength_trials or cfg.trials)
        for v, folder in policies.items():
            jobs[(v, strength)] = (n, trial_chunks(task, c, v, folder, n, seed + cfg.seed_offset, cfg.n_envs))
    flat = [j for _, js in jobs.values() for j in js]
    parts = map_chunks(flat) if map_chunks is not None else pool_map(flat, cfg.n_envs, progress)
    if len(parts) != len(flat):
        raise RuntimeError(f"evaluate: {len(flat)} chunks of trials were run, {len(parts)} came back")
    frames, rows, at = [], {}, 0
    for (variant, strength), (n, js) in jobs.items():
        df = trials_frame(parts[at : at + len(js)], n, variant)
        df.insert(1, "strength", strength)
        at += len(js)
        frames.append(df)
        rows[(variant, strength)] = summarize(df, control.success)
    summary = {}
    for variant in policies:
        s = {**rows[(variant, "default")], **sizes}
        for strength in cfg.strengths:
            s[f"success_rate@{strength}"] = rows[(variant, strength)]["success_rate"]
            s[f"trials@{strength}"] = rows[(variant, strength)]["trials"]
        summary[variant] = s
    return pd.concat(frames, ignore_index=True), summary
