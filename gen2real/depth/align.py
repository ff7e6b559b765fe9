"""Metric alignment of relative video depth (the paper's global depth-scale alignment).

1. One scale and shift for the whole sequence, fitted by robust least squares between the
   first predicted frame and the Scene's metric first depth frame. The robust loss discards
   what differs between the two (a hand already in view, blur at edges).
2. Optionally each frame's own scale and shift against the aligned first frame, on the
   pixels that stay static (robust again: the moving hand and object are outliers), which
   removes the network's frame-to-frame flicker.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from gen2real.config.schema import DepthAlignConfig
from gen2real.errors import Gen2RealError


class DepthAlignmentError(Gen2RealError, ValueError):
    """The depth cannot be aligned (empty reference, too few valid pixels)."""


def robust_affine(pred: np.ndarray, target: np.ndarray, cfg: DepthAlignConfig, rng) -> tuple[float, float, float]:
    """``(scale, shift, inlier fraction)`` minimising robust ``scale * pred + shift - target``."""
    if len(pred) < 50:
        raise DepthAlignmentError(f"only {len(pred)} valid pixels to align on (need 50)")
    if len(pred) > cfg.max_pixels:
        idx = rng.choice(len(pred), cfg.max_pixels, replace=False)
        pred, target = pred[idx], target[idx]
    A = np.stack([pred, np.ones_like(pred)], axis=1)
    x0 = np.linalg.lstsq(A, target, rcond=None)[0]
    res = least_squares(lambda x: A @ x - target, x0, loss=cfg.robust_loss, f_scale=cfg.f_scale)
    r = np.abs(A @ res.x - target)
    return float(res.x[0]), float(res.x[1]), float((r < 3 * cfg.f_scale).mean())


def align_depth(relative: np.ndarray, reference: np.ndarray, cfg: DepthAlignConfig, seed: int = 0):
    """Metric depth (T, H, W) float32 from relative depth and the metric reference frame (H, W).

    Returns ``(depth, info)`` with the global and per-frame scales and shifts.
    """
    ref_valid = reference > 0
    if not ref_valid.any():
        raise DepthAlignmentError("the Scene's first depth frame is empty: nothing to align the video depth to")
    if not np.all(np.isfinite(relative)):
        raise DepthAlignmentError("the predicted depth holds NaN or Inf")
    rng = np.random.default_rng(seed)
    s, b, inliers = robust_affine(relative[0][ref_valid].astype(np.float64), reference[ref_valid].astype(np.float64),
                                  cfg, rng)  # fmt: skip
    depth = (s * relative.astype(np.float64) + b).astype(np.float32)
    frame_scale, frame_shift = np.ones(len(depth)), np.zeros(len(depth))
    if cfg.per_frame and len(depth) > 1:
        anchor = depth[0]
        for t in range(1, len(depth)):
            m = ref_valid & (anchor > 0)
            st, bt, _ = robust_affine(depth[t][m].astype(np.float64), anchor[m].astype(np.float64), cfg, rng)
            depth[t] = st * depth[t] + bt
            frame_scale[t], frame_shift[t] = st, bt
    depth[~np.isfinite(depth) | (depth <= 0)] = 0.0
    info = {"scale": s, "shift": b, "inlier_fraction": inliers,
            "frame_scale": frame_scale.tolist(), "frame_shift": frame_shift.tolist()}  # fmt: skip
    return depth, info


def depth_metrics(pred: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """AbsRel and δ<1.25 over pixels valid in both (the standard monocular-depth metrics)."""
    m = (truth > 0) & (pred > 0)
    if not m.any():
        return {"abs_rel": float("nan"), "delta_1_25": float("nan"), "pixels": 0}
    p, t = pred[m].astype(np.float64), truth[m].astype(np.float64)
    ratio = np.maximum(p / t, t / p)
    return {"abs_rel": float(np.mean(np.abs(p - t) / t)), "delta_1_25": float(np.mean(ratio < 1.25)),
            "pixels": int(m.sum())}  # fmt: skip
