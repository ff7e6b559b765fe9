"""Metric alignment of relative video depth (the paper's global depth-scale alignment).

1. One scale and shift for the whole sequence, fitted by robust least squares between the
   first predicted frame and the Scene's metric first depth frame. The robust loss discards
   what differs between the two (a hand already in view, blur at edges).
2. Optionally each frame's own scale and shift against the aligned first frame, which
   removes the network's frame-to-frame flicker. Given the intrinsics ``K`` (the flow gives
   them), the fit is *motion-aware*: each frame's scale, shift and the camera's rigid motion
   since the first frame are fitted together, so that the frame's back-projected depth,
   moved into the first camera, lands on the first frame's depth (robust: the moving hand and
   object are outliers). Without ``K`` it is *pixelwise* (frame t's depth at a pixel against
   the first frame's at the same pixel), which assumes a static camera: a drifting camera is
   then partly absorbed into the depth (measured: a 1 cm / 1° drift left the object 60 % worse
   in the world after the align stage).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from gen2real.config.schema import DepthAlignConfig
from gen2real.errors import Gen2RealError
from gen2real.geometry.camera import smooth_depth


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


def _organized_normals(points: np.ndarray, valid: np.ndarray, max_jump: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals of an organised (H, W, 3) point map from its image-space neighbours, and
    where they are trustworthy (valid, no depth jump over ``max_jump`` to a neighbour)."""
    du = np.zeros_like(points)
    dv = np.zeros_like(points)
    du[:, 1:-1] = points[:, 2:] - points[:, :-2]
    dv[1:-1] = points[2:] - points[:-2]
    n = np.cross(du, dv)
    norm = np.linalg.norm(n, axis=-1)
    ok = valid & (norm > 0)
    for d in (du, dv):
        ok &= np.abs(d[..., 2]) < 2 * max_jump
    ok[[0, -1]] = False
    ok[:, [0, -1]] = False
    n = n / np.maximum(norm, 1e-12)[..., None]
    n *= -np.sign((n * points).sum(-1, keepdims=True) + 1e-12)  # toward the camera
    return n, ok


def _plane_residual(x, d, rays, q, n):
    """Point-to-plane distances of ``(x[0] d + x[1]) rays`` moved by ``x[2:8]`` to ``q``, ``n``."""
    Y = (x[0] * d + x[1])[:, None] * rays
    return ((Y @ Rotation.from_rotvec(x[2:5]).as_matrix().T + x[5:8] - q) * n).sum(1)


def _plane_jacobian(x, d, rays, q, n):
    R = Rotation.from_rotvec(x[2:5]).as_matrix()
    RY = ((x[0] * d + x[1])[:, None] * rays) @ R.T
    # the rotation's columns: the small-angle derivative about the current rotation, δ(R·Y) = δω × R·Y
    return np.concatenate([((d[:, None] * rays) @ R.T * n).sum(1, keepdims=True),
                           (rays @ R.T * n).sum(1, keepdims=True), np.cross(RY, n), n], axis=1)  # fmt: skip


def anchor_surface(anchor: np.ndarray, K: np.ndarray, cfg: DepthAlignConfig) -> tuple[np.ndarray, ...]:
    """The first frame's smoothed surface for :func:`motion_aware_affine`, once per video:
    ``(points (H, W, 3), normals (H, W, 3), trustworthy (H, W))`` in its camera."""
    a = smooth_depth(anchor, cfg.motion_smooth_px).astype(np.float64)  # a network's per-pixel noise
    h, w = a.shape
    av, au = np.mgrid[0:h, 0:w]
    Q = np.stack([(au - K[0, 2]) / K[0, 0] * a, (av - K[1, 2]) / K[1, 1] * a, a], axis=-1)
    N, good = _organized_normals(Q, a > 0, cfg.f_scale)
    return Q, N, good


def motion_aware_affine(depth: np.ndarray, surface: tuple[np.ndarray, ...], K: np.ndarray, cfg: DepthAlignConfig,
                        rng, x0: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
    """``[scale, shift, rotvec (3), translation (3)]`` such that ``scale * depth + shift``,
    back-projected through ``K`` and moved by the rigid motion into the anchor's camera, lies on
    the anchor's ``surface`` (:func:`anchor_surface` of the first frame's metric depth).
    Projective point-to-plane ICP: each round associates every point with the anchor pixel it
    projects to, then solves the robust least squares of the point-to-plane distances (the
    moving hand and object are outliers)."""
    depth = smooth_depth(depth, cfg.motion_smooth_px)
    v, u = np.nonzero(depth > 0)
    if len(v) < 50:
        raise DepthAlignmentError(f"only {len(v)} valid pixels to align on (need 50)")
    if len(v) > cfg.motion_pixels:
        idx = rng.choice(len(v), cfg.motion_pixels, replace=False)
        v, u = v[idx], u[idx]
    d = depth[v, u].astype(np.float64)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    rays = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(d)], axis=1)
    Q, N, good = surface
    h, w = good.shape
    x = np.array([1.0, 0, 0, 0, 0, 0, 0, 0]) if x0 is None else np.asarray(x0, float).copy()
    for gate in np.geomspace(cfg.motion_gate_m[0], cfg.motion_gate_m[1], cfg.motion_rounds):
        R = Rotation.from_rotvec(x[2:5]).as_matrix()
        X = ((x[0] * d + x[1])[:, None] * rays) @ R.T + x[5:8]
        z = np.maximum(X[:, 2], 1e-6)
        pu = np.rint(fx * X[:, 0] / z + cx).astype(int)
        pv = np.rint(fy * X[:, 1] / z + cy).astype(int)
        inb = (pu >= 0) & (pu < w) & (pv >= 0) & (pv < h)
        sel = np.flatnonzero(inb)
        sel = sel[good[pv[sel], pu[sel]]]
        q, n = Q[pv[sel], pu[sel]], N[pv[sel], pu[sel]]
        sel_ok = np.abs(((X[sel] - q) * n).sum(1)) < gate
        sel, q, n = sel[sel_ok], q[sel_ok], n[sel_ok]
        if len(sel) < 50:
            raise DepthAlignmentError(f"only {len(sel)} pixels of a frame overlap the first frame's surface")
        x = least_squares(_plane_residual, x, jac=_plane_jacobian, loss=cfg.robust_loss, max_nfev=20,
                          f_scale=min(cfg.f_scale, gate / 3), args=(d[sel], rays[sel], q, n)).x  # fmt: skip
    return x


def align_depth(relative: np.ndarray, reference: np.ndarray, cfg: DepthAlignConfig, seed: int = 0,
                K: np.ndarray | None = None):  # fmt: skip
    """Metric depth (T, H, W) float32 from relative depth and the metric reference frame (H, W).

    Returns ``(depth, info)`` with the global and per-frame scales and shifts (and, when the
    fit was motion-aware, each frame's camera motion ``T_cam0_cam`` it found).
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
    motion = np.repeat(np.eye(4)[None], len(depth), 0)
    aware = K is not None and cfg.motion_aware
    if cfg.per_frame and len(depth) > 1:
        anchor = np.where(ref_valid, depth[0], 0.0)
        x = None
        if aware:
            K = np.asarray(K, float)
            surface = anchor_surface(anchor, K, cfg)
        for t in range(1, len(depth)):
            if aware:
                x = motion_aware_affine(np.where(ref_valid, depth[t], 0.0), surface, K, cfg, rng, x)
                st, bt = float(x[0]), float(x[1])
                motion[t, :3, :3], motion[t, :3, 3] = Rotation.from_rotvec(x[2:5]).as_matrix(), x[5:8]
            else:
                m = ref_valid & (anchor > 0)
                st, bt, _ = robust_affine(depth[t][m].astype(np.float64), anchor[m].astype(np.float64), cfg, rng)
            depth[t] = st * depth[t] + bt
            frame_scale[t], frame_shift[t] = st, bt
    depth[~np.isfinite(depth) | (depth <= 0)] = 0.0
    info = {"scale": s, "shift": b, "inlier_fraction": inliers, "per_frame": "motion" if aware else "pixel",
            "frame_scale": frame_scale.tolist(), "frame_shift": frame_shift.tolist()}  # fmt: skip
    if aware:
        info["T_cam0_cam"] = motion.tolist()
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
