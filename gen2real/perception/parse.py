"""Stage 3, parse: the object and the hand of a video, each in its frame's camera.

The object goes first: its tracker segments every frame (hand, object, background masks); the
hand fitter then uses those hand masks, with the object's as occluders (a skin point hidden
behind the object is not a silhouette error). Either backend can be swapped for a network
adapter (:mod:`gen2real.perception.adapters`) with the same outputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gen2real.config.schema import ParseConfig
from gen2real.perception.hand_fit import HandFit, HandFitter
from gen2real.perception.object_track import ObjectTrack, ObjectTracker, sample_model
from gen2real.perception.segment import segment_frame
from gen2real.trajectory import ObjectTrajectory


@dataclass(frozen=True, eq=False)
class ParseResult:
    """The parse of a video: the tracked ``object`` and the fitted ``hand`` (each carrying its
    camera-frame trajectory, ``.trajectory``, and its per-frame diagnostics) and the per-frame
    hand and object masks (T, H, W) bool."""

    object: ObjectTrack
    hand: HandFit
    hand_masks: list[np.ndarray]
    object_masks: list[np.ndarray]


def _check_inputs(rgb: np.ndarray, depth: np.ndarray) -> None:
    if rgb.ndim != 4 or rgb.shape[-1] != 3 or depth.shape != rgb.shape[:3]:
        raise ValueError(f"rgb (T, H, W, 3) and depth (T, H, W) must agree, got {rgb.shape} and {depth.shape}")
    if not np.all(np.isfinite(depth)):
        raise ValueError("the depth video holds NaN or Inf")
    empty = [i for i, d in enumerate(depth) if (d > 0).sum() < 100]
    if empty:
        raise ValueError(f"the depth map is empty in frame(s) {empty[:5]}{'...' if len(empty) > 5 else ''}")


def object_surfaces(obj: ObjectTrajectory, mesh, n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray] | None]:
    """Per frame, ``n`` surface samples (n, 3) and outward normals (n, 3) of the object posed in
    ``obj``'s frame (``None`` where its pose is not valid): what the hand fit keeps its skin out of."""
    pts, nrm = sample_model(*mesh, n, seed)
    return [(pts @ T[:3, :3].T + T[:3, 3], nrm @ T[:3, :3].T) if ok else None
            for T, ok in zip(obj.T_object, obj.valid, strict=True)]  # fmt: skip


def parse_video(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, mesh: tuple[np.ndarray, np.ndarray],
                cfg: ParseConfig, seed: int = 0, progress=None, *, fps: float) -> ParseResult:  # fmt: skip
    """Parse the object (mesh ``(vertices, faces)``) and the hand from RGB-D frames: ``rgb``
    (T, H, W, 3) uint8 and metric ``depth`` (T, H, W) m of a video at ``fps``, intrinsics ``K``
    (3, 3). Both trajectories come out in each frame's camera."""
    _check_inputs(rgb, depth)

    def part(lo, hi):
        return None if progress is None else (lambda f: progress(lo + (hi - lo) * f))

    if cfg.object.backend == "foundationpose":
        from gen2real.perception.adapters import FoundationPoseAdapter

        obj = FoundationPoseAdapter(cfg.object.foundationpose).track(
            rgb, depth, K, mesh, fps=fps, progress=part(0.0, 0.4)
        )
        masks = [segment_frame(rgb[i], depth[i], K, object_prior=None) for i in range(len(rgb))]
        hand_masks = [m.hand for m in masks]
        silhouettes = ObjectTracker(*mesh, K, cfg.object, seed)
        object_masks = [silhouettes.silhouette(T, depth[i].shape, dilate=1)
                        for i, T in enumerate(obj.trajectory.T_object)]  # fmt: skip
    else:
        tracker = ObjectTracker(*mesh, K, cfg.object, seed)
        obj = tracker.track(rgb, depth, fps=fps, progress=part(0.0, 0.4))
        hand_masks = [m.hand for m in obj.masks]
        object_masks = [m.object for m in obj.masks]
    if cfg.hand.backend == "hamer":
        from gen2real.perception.adapters import HamerAdapter

        hand = HamerAdapter(cfg.hand.hamer).parse(rgb, depth, K, hand_masks, fps=fps, progress=part(0.4, 1.0))
    else:
        surfaces = object_surfaces(obj.trajectory, mesh, cfg.hand.surface_points, seed)
        hand = HandFitter(K, cfg.hand, seed).fit(depth, hand_masks, object_masks, fps=fps, progress=part(0.4, 1.0),
                                                 surfaces=surfaces)  # fmt: skip
    return ParseResult(obj, hand, hand_masks, object_masks)


def parse_metrics(res: ParseResult, frames: int) -> tuple[dict, dict]:
    """What the HandTrajectory's and the ObjectTrajectory's manifests report of a parse."""
    hand, obj = res.hand, res.object
    h, o = hand.trajectory, obj.trajectory
    hand_metrics = {
        "frames": frames,
        "valid_fraction": float(h.valid.mean()),
        "mean_confidence": float(h.confidence[h.valid].mean()) if h.valid.any() else 0.0,
        "mean_residual_mm": float(np.mean(hand.residual[h.valid]) * 1000) if h.valid.any() else None,
        "initialisations": hand.method.count("init"),
        "seconds_per_frame": hand.seconds / frames,
    }
    obj_metrics = {
        "frames": frames,
        "valid_fraction": float(o.valid.mean()),
        "mean_fitness": float(o.fitness[o.valid].mean()) if o.valid.any() else None,
        "reregistrations": sum(m.startswith("reregistered") for m in obj.method),
        "occluded_frames": sum(m.endswith("+occluded") for m in obj.method),
        "seconds_per_frame": obj.seconds / frames,
    }
    return hand_metrics, obj_metrics
