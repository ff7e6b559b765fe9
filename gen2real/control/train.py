"""Stage 7: train the grasping policy with stable-baselines3 PPO.

Vectorized environments (one worker process each with ``vec_env: subproc``), observations
normalized by ``VecNormalize`` (its statistics are saved beside the policy and frozen for
evaluation), seeded end to end (``PPO(seed)``, each worker ``seed + rank``). A residual
policy's initial action is ~0 (SB3 initializes the action head with gain 0.01) and its exploration
noise ``exp(log_std_init)``, so residual training starts near anchor replay; the step-0 validation
candidate is anchor replay exactly (:func:`zero_residual`).

With ``keep_best`` the saved policy is the best checkpoint, not necessarily the last one: PPO
on these tasks can find a grasp and then lose it late in a run, and a residual can make an
anchor that already grasps worse before it makes it better. With ``validation_trials`` > 0
"best" is measured on **validation trials**: the deterministic policy on a fixed set of
randomized trials (seed ``seed + VALIDATION_SEED``, never an evaluation seed), before
training (the anchor with a zero residual, :func:`zero_residual`), every ``validation_every``
environment steps and at the end; the highest success rate wins, ties to the lower mean worst-step translation
error. With ``validation_trials: 0`` it is the training success rate over the last
``best_window`` episodes (checked at every rollout's end). The normalization statistics are
saved with each checkpoint; the learning curve marks the one kept.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from contextlib import contextmanager, nullcontext
from pathlib import Path

import numpy as np

from gen2real.config.schema import ControlConfig, PolicyConfig
from gen2real.control.env import GraspEnv, GraspTask
from gen2real.procs import WorkerFactory
from gen2real.threads import limited, start_worker

POLICY_FILE = "policy.zip"
NORMALIZATION_FILE = "vecnormalize.pkl"
VALIDATION_SEED = 50_000  # validation trials' seed offset (evaluation uses EvaluateConfig.seed_offset)


def validate(model, env: GraspEnv, trials: int, seed: int) -> tuple[float, float]:
    """``(success rate, mean worst-step translation error m)`` of the deterministic ``model``
    (its VecNormalize statistics as they are now) on ``trials`` trials of ``env`` (which must
    not stop on failure), the same trials every call."""
    norm = model.get_vec_normalize_env()
    success, worst = [], []
    for i in range(trials):
        obs, _ = env.reset(seed=seed if i == 0 else None)
        while True:
            o = norm.normalize_obs(obs[None]) if norm is not None else obs[None]
            action, _ = model.predict(o.astype(np.float32), deterministic=True)
            obs, _, term, trunc, info = env.step(action[0])
            if term or trunc:
                break
        trial = info.get("trial", {})
        success.append(bool(trial.get("success", False)))
        worst.append(min(float(trial.get("max_translation_m", 1.0)), 1.0))
    return float(np.mean(success)), float(np.mean(worst))


def _make(task: GraspTask, control: ControlConfig, mode: str, seed: int, workers: int = 0):
    """An env factory; ``workers``: how many worker processes run such envs at once (0: the env
    runs in this process and keeps its threads)."""

    def build():
        from stable_baselines3.common.monitor import Monitor

        if workers:  # this worker's share of its owner's threads (gen2real.threads)
            start_worker(workers)
        return Monitor(GraspEnv(task, control, mode=mode, seed=seed), info_keywords=("is_success",))

    return build


def make_vec_env(task: GraspTask, control: ControlConfig, mode: str, n_envs: int, seed: int, kind: str = "subproc"):
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    subproc = kind == "subproc" and n_envs > 1
    fns = [_make(task, control, mode, seed + i, n_envs if subproc else 0) for i in range(n_envs)]
    if subproc:  # workers ignore Ctrl-C and die with this process (gen2real.procs)
        return SubprocVecEnv([WorkerFactory(os.getpid(), fn) for fn in fns], start_method="spawn")
    return DummyVecEnv(fns)


def close_vec_env(vec, interrupted: bool, join_s: float = 5.0) -> None:
    """Close a training vec env. Interrupted (Ctrl-C, an error), a :class:`SubprocVecEnv`'s workers
    are terminated instead of asked to close: SB3's ``close`` first receives the results of a step
    it believes pending, and a ``KeyboardInterrupt`` inside ``step_wait`` can leave it waiting for a
    result it already took; the run then never ends (the workers ignore SIGINT)."""
    inner = vec.unwrapped
    processes = getattr(inner, "processes", None)
    if not interrupted or processes is None:
        vec.close()
        return
    for p in processes:
        p.terminate()
    for p in processes:
        p.join(timeout=join_s)
        if p.is_alive():
            p.kill()
    for r in inner.remotes:
        r.close()
    inner.closed = True


# one torch thread for PPO whatever the budget: its MLP is far too small to gain from more, and the
# trained policy does not depend on the machine's thread count; the env workers take their share
@limited(1)
def make_ppo(vec, cfg: PolicyConfig, seed: int):
    """The PPO model ``train_policy`` trains (SB3's own initialization: its action head's 0.01 gain)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    model = PPO("MlpPolicy", vec, n_steps=cfg.n_steps, batch_size=cfg.batch_size, n_epochs=cfg.n_epochs,
               learning_rate=_schedule(cfg), gamma=cfg.gamma, gae_lambda=cfg.gae_lambda,
               clip_range=cfg.clip_range, ent_coef=cfg.ent_coef, target_kl=cfg.target_kl, seed=seed,
               device="cpu", verbose=0,
               policy_kwargs={"net_arch": list(cfg.net_arch), "log_std_init": cfg.log_std_init})  # fmt: skip
    # a logger of our own, writing nowhere (the learning curve is the callback's): without one, each
    # ``learn`` makes SB3 create an empty folder SB3-<date> in the temp dir, left behind for good
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


@contextmanager
def zero_residual(model):
    """``model`` with its action head (the mean's last layer) at exactly zero, restored on exit: a
    residual policy that is anchor replay itself. The step-0 validation candidate is this, not SB3's
    initialization: its ~0.01 gain residual already breaks an anchor that grasps within millimetres
    (the cracker box's: 98.5 % nominal replay, 4.5 % with it). Training itself starts from SB3's
    initialization: from a zeroed head, Adam moves every weight of it the same way at once and PPO
    lost the drill's grasp for good (validation 0.75 → 0.31 → 0, training success 0; SB3's: 1.0 at
    92k steps, `/work/scratch/init_ab.py`, stop 36)."""
    import torch

    head = model.policy.action_net
    saved = head.weight.detach().clone(), head.bias.detach().clone()
    with torch.no_grad():
        head.weight.zero_()
        head.bias.zero_()
    try:
        yield model
    finally:
        with torch.no_grad():
            head.weight.copy_(saved[0])
            head.bias.copy_(saved[1])


def train_policy(
    task: GraspTask,
    control: ControlConfig,
    cfg: PolicyConfig,
    seed: int,
    out_dir: Path,
    progress: Callable[[float], None] | None = None,
    progress_bar: bool = False,
) -> dict:
    """Train; writes ``policy.zip``, ``vecnormalize.pkl``, ``learning_curve.csv`` and
    ``learning_curve.png`` into ``out_dir`` and returns the training metrics."""
    import pandas as pd
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    rows: list[dict] = []
    vals: list[dict] = []
    best = {"success": -1.0, "error": np.inf, "timesteps": 0}
    best_dir = out_dir / "best"
    validating = cfg.keep_best and cfg.validation_trials > 0
    val_env = None
    if validating:
        val_env = GraspEnv(task, control.model_copy(update={"terminate_on_failure": False}), mode=cfg.mode, seed=seed)
    next_val = [cfg.validation_every]

    def save_best(model, rate: float, error: float, timesteps: int) -> None:
        best.update(success=rate, error=error, timesteps=timesteps)
        best_dir.mkdir(parents=True, exist_ok=True)
        save_policy(model, best_dir / POLICY_FILE)
        model.get_vec_normalize_env().save(str(best_dir / NORMALIZATION_FILE))

    def run_validation(model, timesteps: int) -> bool:
        """Validate ``model``; keep it as the best if it is. Returns whether it was."""
        rate, error = validate(model, val_env, cfg.validation_trials, seed + VALIDATION_SEED)
        vals.append({"timesteps": timesteps, "success": rate, "max_translation_m": error})
        if (rate, -error) > (best["success"], -best["error"]):
            save_best(model, rate, error, timesteps)
            return True
        return False

    class Curve(BaseCallback):
        def _on_training_start(self) -> None:
            if validating:  # the untrained policy: anchor replay itself in residual mode
                with zero_residual(self.model) if cfg.mode == "residual" else nullcontext():
                    run_validation(self.model, 0)

        def _on_rollout_end(self) -> None:
            if validating:
                if self.num_timesteps >= next_val[0]:
                    next_val[0] += cfg.validation_every
                    run_validation(self.model, int(self.num_timesteps))
                return
            if not cfg.keep_best or len(rows) < cfg.best_window:
                return
            rate = float(np.mean([r["success"] for r in rows[-cfg.best_window :]]))
            if rate > best["success"]:
                save_best(self.model, rate, np.inf, int(self.num_timesteps))

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                ep = info.get("episode")
                if ep is not None:
                    rows.append({"timesteps": self.num_timesteps, "return": float(ep["r"]), "length": int(ep["l"]),
                                 "success": float(info.get("is_success", False))})  # fmt: skip
            if progress is not None and self.n_calls % 50 == 0:
                progress(100.0 * self.num_timesteps / cfg.total_timesteps)
            return True

    torch.manual_seed(seed)
    vec = make_vec_env(task, control, cfg.mode, cfg.n_envs, seed, cfg.vec_env)
    interrupted = True
    try:
        vec = VecNormalize(vec, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=cfg.gamma)
        model = make_ppo(vec, cfg, seed)
        t0 = time.perf_counter()
        model.learn(total_timesteps=cfg.total_timesteps, callback=Curve(), progress_bar=progress_bar)
        wall = time.perf_counter() - t0
        out_dir.mkdir(parents=True, exist_ok=True)
        final_rate = float(np.mean([r["success"] for r in rows[-cfg.best_window :]])) if rows else 0.0
        # the final model is validated too; without validation it is best unless a checkpoint did better
        final_is_best = run_validation(model, int(model.num_timesteps)) if validating else best["success"] <= final_rate
        kept = "final"
        if cfg.keep_best and not final_is_best and (best_dir / POLICY_FILE).exists():
            import shutil

            shutil.move(best_dir / POLICY_FILE, out_dir / POLICY_FILE)
            shutil.move(best_dir / NORMALIZATION_FILE, out_dir / NORMALIZATION_FILE)
            kept = "best"
        else:
            save_policy(model, out_dir / POLICY_FILE)
            vec.save(str(out_dir / NORMALIZATION_FILE))
        if best_dir.exists():
            import shutil

            shutil.rmtree(best_dir)
        interrupted = False
    finally:
        close_vec_env(vec, interrupted)
    curve = pd.DataFrame(rows, columns=["timesteps", "return", "length", "success"])
    curve.to_csv(out_dir / "learning_curve.csv", index=False)
    validation = pd.DataFrame(vals, columns=["timesteps", "success", "max_translation_m"])
    if validating:
        validation.to_csv(out_dir / "validation.csv", index=False)
    kept_at = best["timesteps"] if kept == "best" else int(model.num_timesteps)
    marker = kept_at if kept == "best" or validating else None
    title = f"PPO ({cfg.mode}), seed {seed}"
    learning_curve_plot(curve, out_dir / "learning_curve.png", title, marker, validation if validating else None)
    tail = curve.tail(max(1, len(curve) // 10))
    if validating:
        extra = {"kept_validation_success": round(best["success"], 4),
                 "kept_validation_max_translation_m": round(best["error"], 5),
                 "validation_trials": cfg.validation_trials, "validations": len(validation)}  # fmt: skip
    else:
        extra = {"kept_train_success": round(best["success"] if kept == "best" else final_rate, 4)}
    return {
        "robot": task.robot.name,  # what the policy acts on: its observation and action sizes
        "observation_size": int(model.observation_space.shape[0]),
        "action_size": int(model.action_space.shape[0]),
        "kept": kept,
        "kept_at_timesteps": kept_at,
        **extra,
        "wall_s": round(wall, 2),
        "timesteps": int(model.num_timesteps),
        "env_steps_per_s": round(model.num_timesteps / wall, 1),
        "episodes": len(curve),
        "final_train_success": round(float(tail["success"].mean()), 4) if len(curve) else 0.0,
        "final_train_return": round(float(tail["return"].mean()), 3) if len(curve) else 0.0,
    }


def _schedule(cfg: PolicyConfig):
    """The learning rate: constant, or linear from ``learning_rate`` to ``learning_rate_final``
    (SB3 calls it with the remaining progress, 1 → 0)."""
    if cfg.learning_rate_final is None:
        return cfg.learning_rate
    lr0, lr1 = cfg.learning_rate, cfg.learning_rate_final
    return lambda remaining: lr1 + (lr0 - lr1) * remaining


def learning_curve_plot(curve, path: Path, title: str, kept_at: int | None = None, validation=None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    if len(curve):
        w = max(1, len(curve) // 30)
        x = curve["timesteps"].to_numpy()
        for a, col, label in ((ax[0], "return", "episode return"), (ax[1], "success", "training success rate")):
            y = curve[col].rolling(w, min_periods=1).mean().to_numpy()
            a.plot(x, curve[col].to_numpy(), ".", ms=2, alpha=0.25, color="grey")
            a.plot(x, y, lw=2)
            a.set_xlabel("environment steps")
            a.set_ylabel(label)
            a.grid(alpha=0.3)
            if kept_at is not None:
                a.axvline(kept_at, color="tab:red", ls="--", lw=1, label="checkpoint kept")
                a.legend(loc="lower right", fontsize=8)
    if validation is not None and len(validation):
        ax[1].plot(validation["timesteps"], validation["success"], "o-", color="tab:green", ms=4,
                   label="validation success (deterministic)")  # fmt: skip
        ax[1].legend(loc="lower right", fontsize=8)
    ax[1].set_ylim(-0.05, 1.05)
    fig.suptitle(title)
    fig.savefig(path, dpi=90)
    plt.close(fig)


#: the fixed time stamp of every member of a saved policy (the zip format's earliest)
_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)


def save_policy(model, path: Path) -> None:
    """``model.save(path)``, then the file made a function of the trained model alone, so that the
    same training stores the same artifact (its id is its content's hash). SB3's zip stamps each
    member with the time it was written, ``data`` holds the training's ``start_time`` and its recent
    episodes' wall times (``ep_info_buffer``, training statistics a loaded policy does not need:
    left out), and each pickled class or function comes with readable reprs that carry memory
    addresses; loading reads only their ``:type:`` and ``:serialized:`` entries. The members are
    rewritten with those alone, ``start_time`` 0 and one fixed time stamp, in the same order."""
    import json
    import zipfile

    model.save(path, exclude=["ep_info_buffer", "ep_success_buffer"])
    with zipfile.ZipFile(path) as z:
        members = [(info.filename, z.read(info)) for info in z.infolist()]
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for name, blob in members:
            if name == "data":
                data = json.loads(blob)
                data["start_time"] = 0
                for key, value in data.items():
                    if isinstance(value, dict) and ":serialized:" in value:
                        data[key] = {k: value[k] for k in (":type:", ":serialized:") if k in value}
                blob = json.dumps(data, indent=4).encode()
            z.writestr(zipfile.ZipInfo(name, date_time=_ZIP_EPOCH), blob, compress_type=zipfile.ZIP_DEFLATED)


def load_policy(folder: Path):
    """``(model, normalize)`` of a saved policy (normalization frozen for evaluation)."""
    from stable_baselines3 import PPO

    model = PPO.load(folder / POLICY_FILE, device="cpu")
    return model, folder / NORMALIZATION_FILE


def act_fn(model, normalization_file: Path) -> Callable[[np.ndarray], np.ndarray]:
    """A deterministic ``obs (N, D) → action (N, A)`` with the saved normalization applied."""
    import pickle

    with open(normalization_file, "rb") as f:
        norm = pickle.load(f)
    rms, clip, eps = norm.obs_rms, norm.clip_obs, norm.epsilon

    def act(obs: np.ndarray) -> np.ndarray:
        o = np.clip((obs - rms.mean) / np.sqrt(rms.var + eps), -clip, clip)
        return model.predict(o.astype(np.float32), deterministic=True)[0]

    return act
