"""Stage 5 as a library call: which checkpoint, the refinement, its before/after metrics and its plot.

The per-object flow's task (``tasks/piom.py``) only reads the parents and stores what
:func:`refine_interaction` returns.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gen2real.piom.weights import resolve_weights


@dataclass
class StageOutput:
    """What the stage stores: the refined record, its metrics, timings, the checkpoint and the plot."""

    record: Any
    metrics: dict[str, Any]
    seconds: dict[str, float]
    weights_id: str | None
    plot: dict[str, Any] = field(default_factory=dict)

    def figure(self, path: Path) -> None:
        refinement_figure(path, **self.plot)


def _traj_metrics(tag: str, hand, obj, sdf, hand_model, gt, model_points) -> dict[str, Any]:
    from gen2real.piom.metrics import jerk_mm, physical_metrics, trajectory_errors

    gh, go = (gt.hand_clean, gt.object_clean) if gt is not None else (None, None)
    phys = physical_metrics(hand, obj, sdf, hand_model, gh, go)
    out = {
        f"penetration_mm_{tag}": phys["penetration_mm"],
        f"penetration_max_mm_{tag}": phys["penetration_max_mm"],
        f"hand_jerk_mm_{tag}": jerk_mm(hand.keypoints),
        f"object_jerk_mm_{tag}": jerk_mm(obj.T_object[:, :3, 3]),
    }
    if gt is not None:
        err = trajectory_errors(hand, obj, gh, go, model_points)
        out.update({f"{k}_{tag}": v for k, v in err.items()})
        out[f"contact_distance_mm_{tag}"] = phys["contact_distance_mm"]
    return out


def refine_interaction(
    it,
    mesh: tuple[np.ndarray, np.ndarray],
    parts,
    cfg,
    store=None,
    gt=None,
    seed: int = 0,
    progress: Callable[[float], None] | None = None,
) -> StageOutput:
    """Refine the parsed InteractionTrajectory record ``it`` with ``cfg.backend`` (``model`` or
    ``offset``); metrics before and after (against ``gt``'s clean trajectories when given).

    Raises:
        MissingResourceError / CheckpointError: the checkpoint (``model``).
        RefineError: no valid hand or object frame (the backends check it).
    """
    import torch

    from artifacts_schema.perception import InteractionTrajectoryRecord
    from gen2real.hand import HandModel
    from gen2real.objects.sdf import GridSDF
    from gen2real.perception.object_track import sample_model
    from gen2real.piom.data import object_asset
    from gen2real.piom.physics import physics_step
    from gen2real.piom.refine import refine_with_model, refine_with_offset

    progress = progress or (lambda f: None)
    seconds: dict[str, float] = {}
    hand, obj = it.hand.trajectory(), it.object.trajectory()
    t0 = time.perf_counter()
    sdf = GridSDF(parts, spacing=cfg.data.sdf_spacing_m)
    hand_model = HandModel(n_points=cfg.model.hand_points)
    seconds["sdf"] = time.perf_counter() - t0
    progress(0.2)
    weights_id, info, physics = None, {}, {}
    t0 = time.perf_counter()
    if cfg.backend == "model":
        from gen2real.piom.train import load_checkpoint

        path, weights_id = resolve_weights(cfg.weights, store)
        model = load_checkpoint(path, expect=cfg.model)
        asset = object_asset(it.object_id, *mesh, model.cfg.object_points, model.cfg.object_keypoints, seed=0)
        torch_threads = torch.get_num_threads()
        t1 = time.perf_counter()
        new_hand, new_obj = refine_with_model(hand, obj, model, asset)
        seconds["inference"] = time.perf_counter() - t1
        t1 = time.perf_counter()
        new_hand, physics = physics_step(new_hand, new_obj, sdf, hand_model, cfg.physics, parsed=(hand, obj))
        seconds["physics"] = time.perf_counter() - t1
        info = {
            "weights": weights_id,
            "threads": torch_threads,
            "trained_on": model.meta.get("datasets", {}),
            **physics,
        }
    elif cfg.backend == "offset":
        (new_hand, new_obj), info = refine_with_offset(hand, obj, sdf, hand_model, cfg.offset_contact_m)
    else:
        raise ValueError(f"piom.backend={cfg.backend!r} does not run the stage")
    seconds["refine"] = time.perf_counter() - t0
    progress(0.6)
    model_points = sample_model(*mesh, 2000, seed)[0]
    metrics = {
        "backend": cfg.backend,
        "frames": hand.frames,
        "parsed_valid_fraction": float((hand.valid & obj.valid).mean()),
        **_traj_metrics("before", hand, obj, sdf, hand_model, gt, model_points),
        **_traj_metrics("after", new_hand, new_obj, sdf, hand_model, gt, model_points),
    }
    if cfg.backend == "offset":
        metrics["offset_mm"] = info["offset_mm"]
    metrics.update(physics)
    overlays = [("parsed", hand, obj)]
    if gt is not None:
        overlays.append(("ground_truth", gt.hand_clean, gt.object_clean))
    record = InteractionTrajectoryRecord.from_trajectories(
        new_hand,
        new_obj,
        object_id=it.object_id,
        video_id=it.video_id,
        backend=f"piom-{cfg.backend}",
        hand_backend=it.hand.backend,
        object_backend=it.object.backend,
        T_world_camera=it.T_world_camera,
        hand_points=it.hand_points,
        object_points=it.object_points,
        alignment={**it.alignment, "piom": {"backend": cfg.backend, "source_id": None, **info}},
        overlays=tuple(overlays),
    )
    plot = {
        "times": hand.times,
        "parsed": (hand, obj),
        "refined": (new_hand, new_obj),
        "truth": (gt.hand_clean, gt.object_clean) if gt is not None else None,
        "sdf": sdf,
        "hand_model": hand_model,
        "title": f"{it.object_id}: PIOM ({cfg.backend})",
    }
    progress(1.0)
    return StageOutput(record, metrics, seconds, weights_id, plot)


def refinement_figure(path: Path, times, parsed, refined, truth, sdf, hand_model, title: str) -> None:
    """Parsed vs refined vs true per frame: wrist and object paths (x, y, z), the keypoint error
    against the truth (when there is one) and the penetration depth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gen2real.piom.metrics import signed_distances

    fig, ax = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    styles = (("parsed", parsed, ":"), ("refined", refined, "-"))
    if truth is not None:
        styles = (*styles, ("true", truth, "--"))
    for label, (h, o), ls in styles:
        for k, c in enumerate("rgb"):
            ax[0, 0].plot(times, h.transl[:, k] * 100, c + ls, lw=1.2, label=f"{label} {'xyz'[k]}" if k == 0 else None)
            ax[0, 1].plot(times, o.T_object[:, k, 3] * 100, c + ls, lw=1.2, label=label if k == 0 else None)
        depth = np.maximum(-signed_distances(h, o, sdf, hand_model).min(1), 0.0) * 1e3
        ax[1, 1].plot(times, depth, "k" + ls, lw=1.2, label=label)
        if truth is not None and label != "true":
            err = np.linalg.norm(h.keypoints - truth[0].keypoints, axis=-1).mean(1) * 1e3
            ax[1, 0].plot(times, err, "k" + ls, lw=1.2, label=label)
    ax[0, 0].set(title="wrist (x red, y green, z blue)", ylabel="cm")
    ax[0, 1].set(title="object origin", ylabel="cm")
    ax[1, 0].set(
        title="MPJPE vs GroundTruth (clean)" if truth is not None else "no GroundTruth", ylabel="mm", xlabel="s"
    )
    ax[1, 1].set(title="deepest hand point inside the object", ylabel="mm", xlabel="s")
    for a in ax.flat:
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
