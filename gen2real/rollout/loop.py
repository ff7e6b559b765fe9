"""Stage 9's trials: each variant's policy on the sim twin over randomized trials (object pose as
in ``evaluate``, and the arm's base within its calibration tolerance), judged by ``evaluate``'s
criteria, and a few trials recorded whole (every servo cycle, the camera, every safety event).

Trials split into chunks as :mod:`gen2real.control.evaluate`'s do (chunk ``w`` from the generator
seeded ``seed + w``), run by the same pool, so a RolloutLog is reproducible for a seed and chunk
count.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from gen2real.config.schema import ControlConfig, RolloutConfig, SuccessConfig
from gen2real.control.env import GraspTask
from gen2real.control.evaluate import CRITERIA, _policy, pool_map, trial_rows, trials_frame

#: what a trial row says besides evaluate's columns
SAFETY_COLUMNS = ("safety_rule", "unreachable", "peak_tcp_speed", "peak_tcp_acceleration", "peak_joint_step",
                  "peak_hand_force")  # fmt: skip


def _tracker(name: str):
    if name == "sim":
        return None
    from gen2real.rollout.tracking import TwinObjectTracker

    return TwinObjectTracker()


def twin_env(task: GraspTask, control: ControlConfig, rollout: RolloutConfig, mode: str, seed: int,
             record: bool = False):  # fmt: skip
    from gen2real.rollout.twin import TwinEnv

    control = control.model_copy(update={"terminate_on_failure": False})
    return TwinEnv(task, control, rollout, mode=mode, seed=seed, record_commands=record,
                   observe_object=_tracker(rollout.object_source))  # fmt: skip


def run_twin_chunk(job: tuple) -> list[dict]:
    """The rows of one chunk of twin trials, and its timing samples (in the first row)."""
    task, control, rollout, mode, policy_dir, seed, n_trials, rank = job
    env = twin_env(task, control, rollout, mode, seed)
    rows = trial_rows(env, _policy(env, mode, policy_dir), seed, n_trials, rank,
                      extra=lambda e: _tracker_row(e.observe_object))  # fmt: skip
    env.close()
    t = env.timing
    rows[0]["_timing"] = {"cycle": t.cycle, "ik_safety": t.ik_safety, "obs_to_command": t.obs_to_command}
    return rows


def _render(env, poses: list[np.ndarray], camera) -> list[np.ndarray]:
    """The camera's frame of each recorded step, drawn after the trial from its poses (so the
    log's rendering never sits between two servo commands)."""
    import mujoco

    d = env.data
    saved = d.qpos.copy()
    out = []
    for q in poses:
        d.qpos[:] = q
        mujoco.mj_kinematics(env.model, d)
        out.append(camera(env))
    d.qpos[:] = saved
    mujoco.mj_kinematics(env.model, d)
    return out


def _tracker_row(tracker) -> dict:
    """A trial's tracker error (position m, rotation deg: p50, max) and lost frames; the
    tracker's record restarts."""
    if tracker is None or not getattr(tracker, "errors", None):
        return {}
    e = np.asarray(tracker.errors)
    row = {"tracker_error_m_p50": float(np.median(e[:, 0])), "tracker_error_m_max": float(e[:, 0].max()),
           "tracker_error_deg_p50": float(np.median(e[:, 1])), "tracker_error_deg_max": float(e[:, 1].max()),
           "tracker_lost": int(tracker.lost)}  # fmt: skip
    tracker.errors, tracker.lost = [], 0
    return row


def twin_chunks(task: GraspTask, control: ControlConfig, rollout: RolloutConfig, mode: str, policy_dir: Path | None,
                seed: int, chunks: int) -> list[tuple]:  # fmt: skip
    per = math.ceil(rollout.trials / chunks)
    return [(task, control, rollout, mode, str(policy_dir) if policy_dir else None, seed + w, per, w)
            for w in range(chunks)]  # fmt: skip


def timing_summary(samples: dict[str, list[float]]) -> dict[str, float]:
    """p50 / p99 / max in ms of each timing series."""
    out = {}
    for k, v in samples.items():
        a = np.asarray(v, dtype=float) * 1000.0
        if a.size:
            out.update({f"{k}_p50_ms": round(float(np.percentile(a, 50)), 4),
                        f"{k}_p99_ms": round(float(np.percentile(a, 99)), 4),
                        f"{k}_max_ms": round(float(a.max()), 4), f"{k}_n": int(a.size)})  # fmt: skip
    return out


def summarize_twin(df: pd.DataFrame, cfg: SuccessConfig) -> dict:
    """Success, each criterion's pass rate, and what stopped trials (safety rules, out of reach)."""
    out = {"trials": len(df), "success_rate": round(float(df["success"].mean()), 4)}
    for name, (col, thr) in CRITERIA.items():
        out[f"pass_{name}"] = round(float((df[col] < getattr(cfg, thr)).mean()), 4)
        out[f"{col}_mean"] = round(float(df[col].mean()), 5)
    rules = df["safety_rule"].fillna("")
    out["safety_stops"] = int((rules != "").sum())
    out["safety_rules"] = {r: int(n) for r, n in rules[rules != ""].value_counts().items()}
    out["unreachable"] = int(df["unreachable"].sum())
    out["diverged"] = int(df["diverged"].sum())
    for k in ("peak_tcp_speed", "peak_tcp_acceleration", "peak_joint_step", "peak_hand_force"):
        out[f"{k}_max"] = round(float(df[k].max()), 4)
    return out


def run_rollouts(task: GraspTask, control: ControlConfig, rollout: RolloutConfig, policies: dict[str, Path | None],
                 seed: int, workers: int = 2, progress=None) -> tuple[pd.DataFrame, dict, dict]:  # fmt: skip
    """Every variant's twin trials: (rows, summary per variant, timing figures)."""
    jobs = {
        v: twin_chunks(task, control, rollout, v, f, seed + rollout.seed_offset, workers) for v, f in policies.items()
    }
    flat = [j for js in jobs.values() for j in js]
    parts = pool_map(flat, workers, progress, run=run_twin_chunk)
    samples: dict[str, list[float]] = {"cycle": [], "ik_safety": [], "obs_to_command": []}
    for part in parts:
        for k, v in part[0].pop("_timing").items():
            samples[k].extend(v)
    frames, summary, at = [], {}, 0
    for variant, js in jobs.items():
        df = trials_frame(parts[at : at + len(js)], rollout.trials, variant)
        at += len(js)
        frames.append(df)
        summary[variant] = summarize_twin(df, control.success)
    return pd.concat(frames, ignore_index=True), summary, timing_summary(samples)


def record_twin_rollout(task: GraspTask, control: ControlConfig, rollout: RolloutConfig, mode: str,
                        policy_dir: Path | None, seed: int, camera=None, env=None, motion=None) -> dict:  # fmt: skip
    """One trial recorded whole: every servo cycle's commanded and reached wrist and joints, each
    policy step's state (and a camera frame when ``camera`` renders one), every safety event.
    ``env``: a prepared twin (default one from the config); ``motion``: the trial's object motion
    ``(dx, dy, yaw)`` (default a random one)."""
    env = env or twin_env(task, control, rollout, mode, seed, record=True)
    act = _policy(env, mode, policy_dir)
    obs, info = env.reset(seed=seed, options={"motion": motion} if motion is not None else None)
    steps, poses = [], []
    while True:
        obs, _, term, trunc, info = env.step(act(obs))
        s = env.state()
        steps.append({"t": float(env.data.time), "q": s["q"], "T_wrist": s["T_wrist"], "T_object": s["T_object"],
                      "tip_forces": s["tip_forces"], "T_object_ref": env._ep.T_world_object[env._t],
                      "T_arm_links": env.arm_link_poses()})  # fmt: skip
        poses.append(env.data.qpos.copy())
        if term or trunc:
            break
    env.close()
    frames = _render(env, poses, camera) if camera is not None else []
    return {"mode": mode, "seed": seed, "trial": info.get("trial"), "success": bool(info.get("is_success", False)),
            "steps": steps, "cycles": env.commands, "frames": frames,
            "events": [{**e.as_dict(), "t": t_sim, "t_wall": e.t} for e, t_sim in env.events],
            "hand_commands": env.safety.hand_commands if env.safety else 0,
            "trial_info": {**_tracker_row(env.observe_object)},
            "joint_names": tuple(task.robot.joints), "tip_names": tuple(task.robot.fingertips),
            "register_names": tuple(d.actuator for d in env.twin.hand_calibration.dofs)}  # fmt: skip
