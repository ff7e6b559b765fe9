"""PIOM benchmark: one 120-frame trajectory refined by the shipped checkpoint, ms per trajectory,
against the issue's 50 ms target, at 1 thread and at the process's share, beside its ablations
(no cross-attention, no PGCA: the same network less one block), the offset backend and the physics
step after the network (``gen2real/piom/physics.py``, timed on a hand pushed into the object), alone
and added to the network's time (what the stage spends).

The trajectory is a synthetic reach-grasp-lift with the default perturbations; the object is a
mesh-sized cloud (the model's ``object_points``); the model is the one ``piom.weights=shipped``
loads (untrained blocks of the ablations are timed with their own random weights: speed only).
"""

from __future__ import annotations

import statistics

import numpy as np
import torch

from benchmarks.timing import repeat_seconds


def _trajectory(frames: int, seed: int = 0):
    from gen2real.piom.configuration import PIOMPerturbConfig
    from gen2real.piom.data import Poses, perturb

    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, frames)
    wrist = np.stack([0.1 - 0.1 * s, 0.02 * np.sin(3 * s), 0.15 - 0.05 * s], 1)
    joints = np.outer(np.clip((s - 0.5) * 3, 0, 1), np.full(45, 0.3))
    obj = np.tile([0.0, 0.0, 0.04], (frames, 1))
    obj[:, 2] += np.clip(s - 0.7, 0, 1) * 0.3
    eye = np.repeat(np.eye(3)[None], frames, 0)
    ones = np.ones(frames, bool)
    clean = Poses(wrist, eye.copy(), joints, obj, eye.copy(), ones, ones)
    return perturb(clean, PIOMPerturbConfig(), rng).trajectories(15.0)


def _pushed_in(hand, obj, sdf, hand_model, depth_m: float = 0.004):
    """``hand`` moved toward the object until its deepest skin point lies ``depth_m`` inside on average."""
    from dataclasses import replace

    from gen2real.piom.physics import deepest, skin_points

    points = skin_points(hand, hand_model)
    centre = obj.T_object[:, :3, 3]
    toward = (centre - hand.transl) / np.linalg.norm(centre - hand.transl, axis=1, keepdims=True)
    for k in range(1, 60):
        shift = 0.005 * k * toward
        if deepest(points + torch.as_tensor(shift)[:, None], obj, sdf).mean() >= depth_m:
            break
    return replace(hand, transl=hand.transl + shift, keypoints=hand.keypoints + shift[:, None])


def bench_piom(frames: int = 120, repeats: int = 9) -> dict:
    from gen2real.config.schema import PIOMConfig
    from gen2real.geometry.sampling import farthest_point_indices
    from gen2real.hand import HandModel
    from gen2real.piom.data import ObjectAsset
    from gen2real.piom.modeling import PIOM
    from gen2real.piom.physics import physics_step
    from gen2real.piom.refine import refine_with_model, refine_with_offset
    from gen2real.piom.train import load_checkpoint
    from gen2real.piom.weights import resolve_weights

    cfg = PIOMConfig()
    path, _ = resolve_weights(cfg.weights)
    shipped = load_checkpoint(path, expect=cfg.model)
    hand, obj = _trajectory(frames)
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(cfg.model.object_points, 3))
    pts = (0.04 * pts / np.linalg.norm(pts, axis=1, keepdims=True)).astype(np.float32)
    asset = ObjectAsset("bench", pts, pts[farthest_point_indices(pts, cfg.model.object_keypoints)],
                        lambda q: q.norm(dim=-1) - 0.04)  # fmt: skip
    models = {"PIOM (shipped)": shipped,
              "no cross-attention": PIOM(cfg.model.model_copy(update={"cross_attention": False})).eval(),
              "no PGCA": PIOM(cfg.model.model_copy(update={"pgca": False})).eval()}  # fmt: skip
    hand_model = HandModel(n_points=cfg.model.hand_points)
    inside = _pushed_in(hand, obj, asset.sdf, hand_model)
    share = torch.get_num_threads()
    rows = []
    for threads in sorted({1, share}):
        torch.set_num_threads(threads)
        for name, model in models.items():
            refine_with_model(hand, obj, model, asset)  # warm-up
            t = repeat_seconds(lambda m=model: refine_with_model(hand, obj, m, asset), repeats)
            rows.append({"backend": name, "threads": threads, "ms": 1e3 * statistics.median(t),
                         "best_ms": 1e3 * min(t)})  # fmt: skip
        t = repeat_seconds(lambda: refine_with_offset(hand, obj, asset.sdf, hand_model), repeats)
        rows.append({"backend": "offset", "threads": threads, "ms": 1e3 * statistics.median(t),
                     "best_ms": 1e3 * min(t)})  # fmt: skip
        # the physics step on its own (its three parts), on a hand pushed millimetres into the object (every
        # translation iteration works), with the unpushed hand as the parse
        t = repeat_seconds(
            lambda: physics_step(inside, obj, asset.sdf, hand_model, cfg.physics, parsed=(hand, obj)), repeats
        )
        rows.append({"backend": "physics step", "threads": threads, "ms": 1e3 * statistics.median(t),
                     "best_ms": 1e3 * min(t)})  # fmt: skip
        net = next(r for r in rows if r["threads"] == threads and r["backend"] == "PIOM (shipped)")
        rows.append({"backend": "PIOM (shipped) + physics step (the stage)", "threads": threads,
                     "ms": net["ms"] + rows[-1]["ms"], "best_ms": net["best_ms"] + rows[-1]["best_ms"]})  # fmt: skip
    torch.set_num_threads(share)
    return {"frames": frames, "target_ms": 50.0, "parameters": sum(p.numel() for p in shipped.parameters()),
            "rows": rows}  # fmt: skip
