"""Training PIOM (the paper's two-stage regime) and its checkpoints.

Stage 1, pretraining: clean trajectories, a fresh perturbation of each every epoch
(:func:`gen2real.piom.data.perturb`). Stage 2, fine-tuning: the trajectories the real stages parsed,
supervised by their GroundTruth. Both draw the paper's augmentations afresh every epoch. Adam,
gradient-norm clipping, a warm-up then cosine learning rate per phase (``piom.train.schedule``);
one seed drives initialisation, batching, perturbation and augmentation.

A checkpoint (``.pt``) holds the model config it was trained with, the state dict and what it was
trained on; :func:`load_checkpoint` refuses one whose format, config or tensor shapes do not match,
naming what differs.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from gen2real.errors import Gen2RealError, MissingResourceError
from gen2real.piom.configuration import PIOMModelConfig, PIOMTrainingConfig
from gen2real.piom.data import ObjectAsset, Pair, augment, collate, perturb
from gen2real.piom.losses import piom_loss
from gen2real.piom.modeling import PIOM, parameter_count

CHECKPOINT_FORMAT = "gen2real.piom"
CHECKPOINT_VERSION = 1


class CheckpointError(Gen2RealError, ValueError):
    """A PIOM checkpoint that cannot be loaded: not one, another format version, or other shapes."""


@dataclass
class TrainLog:
    """Per-epoch means of every loss term, with the phase and the wall time."""

    rows: list[dict[str, Any]] = field(default_factory=list)

    def add(self, **row: Any) -> None:
        self.rows.append(row)

    def frame(self):
        import pandas as pd

        return pd.DataFrame(self.rows)


def _batches(n: int, size: int, rng: np.random.Generator) -> list[np.ndarray]:
    order = rng.permutation(n)
    return [order[i : i + size] for i in range(0, n, size)]


def lr_factor(step: int, steps: int, tc) -> float:
    """The learning rate at ``step`` of ``steps``, a fraction of the phase's rate (``tc``: the
    training config's schedule, warm-up and floor)."""
    if tc.schedule == "constant":
        return 1.0
    warm = int(tc.warmup_fraction * steps)
    if step < warm:
        return (step + 1) / warm
    x = (step - warm) / max(steps - warm, 1)
    return tc.min_lr_fraction + (1.0 - tc.min_lr_fraction) * 0.5 * (1.0 + math.cos(math.pi * min(x, 1.0)))


def run_epochs(
    model: PIOM,
    pairs: Sequence[Pair],
    assets: dict[str, ObjectAsset],
    cfg: PIOMTrainingConfig,
    *,
    epochs: int,
    lr: float,
    phase: str,
    rng: np.random.Generator,
    log: TrainLog,
    on_step: Callable[[int, int, dict], None] | None = None,
    perturbed: bool = True,
) -> None:
    """Train ``model`` for ``epochs`` over ``pairs`` (a pair without a parsed source is perturbed
    afresh each epoch; ``perturbed=False``: its clean target is its input, the "no perturbation
    pretraining" ablation). ``on_step(step, steps, terms)`` after every batch."""
    if epochs <= 0 or not pairs:
        return
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    tc = cfg.train
    steps = epochs * -(-len(pairs) // tc.batch_size)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: lr_factor(s, steps, tc))
    step = 0
    model.train()
    for epoch in range(epochs):
        t0 = time.perf_counter()
        sums: dict[str, float] = {}
        nb = 0
        for idx in _batches(len(pairs), tc.batch_size, rng):
            items, objs = [], []
            for i in idx:
                p = pairs[int(i)]
                src = (
                    p.source
                    if p.source is not None
                    else (perturb(p.target, cfg.perturb, rng) if perturbed else p.target)
                )
                items.append(augment(src, p.target, cfg.augment, rng, tc.max_frames))
                objs.append(assets[p.object_id])
            batch = collate(items, objs)
            pred = model(batch.source, batch.valid, batch.mask, batch.object_points, batch.object_centres)
            loss, terms = piom_loss(
                pred, batch.target, batch.mask, batch.object_points, batch.sdfs, model.hand, cfg.loss
            )
            if not torch.isfinite(loss):
                raise FloatingPointError(f"PIOM's loss became {float(loss)} at {phase} epoch {epoch} ({terms})")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), tc.grad_clip)
            opt.step()
            sched.step()
            for k, v in terms.items():
                sums[k] = sums.get(k, 0.0) + v
            nb += 1
            step += 1
            if on_step is not None:
                on_step(step, steps, terms)
        log.add(
            phase=phase,
            epoch=epoch,
            seconds=time.perf_counter() - t0,
            lr=opt.param_groups[0]["lr"],
            **{k: v / nb for k, v in sums.items()},
        )
    model.eval()


def train_piom(
    pretrain: Sequence[Pair],
    finetune: Sequence[Pair],
    assets: dict[str, ObjectAsset],
    cfg: PIOMTrainingConfig,
    on_step: Callable[[str, int, int, dict], None] | None = None,
    perturbed: bool = True,
) -> tuple[PIOM, TrainLog]:
    """Pretrain on ``pretrain`` (clean, perturbed) then fine-tune on ``finetune`` (parsed pairs)."""
    torch.manual_seed(cfg.train.seed)
    rng = np.random.default_rng(cfg.train.seed)
    model = PIOM(cfg.model)
    log = TrainLog()

    def hook(phase):
        return None if on_step is None else (lambda s, n, t: on_step(phase, s, n, t))

    run_epochs(
        model,
        pretrain,
        assets,
        cfg,
        epochs=cfg.train.pretrain_epochs,
        lr=cfg.train.lr,
        phase="pretrain",
        rng=rng,
        log=log,
        on_step=hook("pretrain"),
        perturbed=perturbed,
    )
    run_epochs(
        model,
        finetune,
        assets,
        cfg,
        epochs=cfg.train.finetune_epochs,
        lr=cfg.train.finetune_lr,
        phase="finetune",
        rng=rng,
        log=log,
        on_step=hook("finetune"),
    )
    return model, log


# -- checkpoints ------------------------------------------------------------------------------
def save_checkpoint(path: Path, model: PIOM, meta: dict[str, Any]) -> None:
    """Write ``model`` (its config, state dict and ``meta``: what it was trained on)."""
    torch.save(
        {
            "format": CHECKPOINT_FORMAT,
            "version": CHECKPOINT_VERSION,
            "model_config": model.cfg.model_dump(mode="json"),
            "parameters": parameter_count(model),
            "state_dict": model.state_dict(),
            "meta": meta,
        },
        path,
    )


def load_checkpoint(path: Path | str, expect: PIOMModelConfig | None = None, setting: str = "piom.weights") -> PIOM:
    """The model of checkpoint ``path``, in eval mode.

    Raises:
        MissingResourceError: no file there (``setting`` names the config key to fix).
        CheckpointError: not a PIOM checkpoint, another version, a config other than ``expect``, or
            tensors of other shapes.
    """
    path = Path(path)
    if not path.is_file():
        raise MissingResourceError(
            f"{setting}: no PIOM checkpoint at {path}; train one with `gen2real piom train` or set {setting} to a "
            ".pt file or a PIOMWeights artifact id"
        )
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # a truncated or foreign file: torch raises many kinds
        raise CheckpointError(f"{path} is not a readable PIOM checkpoint ({type(exc).__name__}: {exc})") from None
    if not isinstance(ck, dict) or ck.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path} is not a PIOM checkpoint (no format {CHECKPOINT_FORMAT!r})")
    if ck.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(
            f"{path} is PIOM checkpoint version {ck.get('version')}; this build reads "
            f"{CHECKPOINT_VERSION}: retrain with `gen2real piom train`"
        )
    try:
        # a checkpoint from before piom.model.wrist_rotation_frame composed the wrist's residual on the left
        cfg = PIOMModelConfig.model_validate({"wrist_rotation_frame": "world", **ck["model_config"]})
    except Exception as exc:
        raise CheckpointError(f"{path}: its model config is not valid here: {exc}") from None
    if expect is not None and cfg != expect:
        diff = {k: (v, getattr(expect, k)) for k, v in cfg.model_dump().items() if getattr(expect, k) != v}
        raise CheckpointError(f"{path} was trained with another piom.model config (checkpoint vs config: {diff})")
    model = PIOM(cfg)
    own = model.state_dict()
    state = ck.get("state_dict", {})
    wrong = [
        f"{k} {tuple(v.shape)} (expected {tuple(own[k].shape)})"
        for k, v in state.items()
        if k in own and tuple(v.shape) != tuple(own[k].shape)
    ]
    missing, extra = sorted(set(own) - set(state)), sorted(set(state) - set(own))
    if wrong or missing or extra:
        raise CheckpointError(
            f"{path} does not fit the PIOM model: "
            + "; ".join(
                x
                for x in (
                    f"wrong shape: {', '.join(wrong[:4])}" if wrong else "",
                    f"missing: {', '.join(missing[:4])}" if missing else "",
                    f"unexpected: {', '.join(extra[:4])}" if extra else "",
                )
                if x
            )
        )
    model.load_state_dict(state)
    model.eval()
    model.meta = ck.get("meta", {})
    return model
