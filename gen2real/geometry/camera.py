"""Pinhole camera geometry in OpenCV's optical convention (x right, y down, z forward).

Pixel coordinates put pixel centres at integers, so an image ``W`` wide has its principal
point at ``cx = W/2 - 0.5``. Depth is the distance along the optical axis (metres).
"""

from __future__ import annotations

import numpy as np


def intrinsics_from_fovy(width: int, height: int, fovy_deg: float) -> tuple[float, float, float, float]:
    """``(fx, fy, cx, cy)`` of a square-pixel camera with vertical field of view ``fovy_deg``."""
    fy = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2.0)
    return float(fy), float(fy), width / 2.0 - 0.5, height / 2.0 - 0.5


def look_at_optical(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """``T_world_camera`` (4, 4) of an optical frame at ``eye`` looking at ``target``."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("camera looks straight along the up vector; choose another elevation")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = eye
    return T


def spherical_eye(target: np.ndarray, distance: float, elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    """Camera position ``distance`` from ``target``; azimuth 0 puts it on the -x side looking +x."""
    el, az = np.deg2rad(elevation_deg), np.deg2rad(azimuth_deg)
    forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)])
    return np.asarray(target, dtype=np.float64) - distance * forward


def backproject(depth: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Camera-frame points (N, 3) of the valid (``depth > 0``, and ``mask``) pixels, row-major."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    valid = depth > 0
    if mask is not None:
        valid &= mask
    z = depth[valid].astype(np.float64)
    x = (u[valid] - K[0, 2]) * z / K[0, 0]
    y = (v[valid] - K[1, 2]) * z / K[1, 1]
    return np.stack([x, y, z], axis=1)


def smooth_depth(depth: np.ndarray, sigma: float, mask: np.ndarray | None = None) -> np.ndarray:
    """Gaussian smoothing (``sigma`` px) of a depth map over its valid pixels (``depth > 0``, and
    ``mask`` where given) only, by normalised convolution: nothing outside bleeds in; pixels
    with less than half their weight valid become 0 (no depth)."""
    from scipy.ndimage import gaussian_filter

    valid = depth > 0 if mask is None else (depth > 0) & mask
    if sigma <= 0:
        return np.where(valid, depth, 0.0)
    num = gaussian_filter(np.where(valid, depth, 0.0).astype(np.float64), sigma)
    den = gaussian_filter(valid.astype(np.float64), sigma)
    return np.where(valid & (den > 0.5), num / np.maximum(den, 1e-12), 0.0)


def project_mask(points_cam: np.ndarray, K: np.ndarray, shape: tuple[int, int], dilate: int = 0,
                 spacing_m: float = 0.0) -> np.ndarray:  # fmt: skip
    """Pixels that camera-frame surface samples project to. ``spacing_m`` (the samples' typical
    spacing on the surface) closes the gaps between them: a large object near the camera spans
    more pixels than it has samples. Then dilated by ``dilate`` px."""
    from scipy import ndimage

    z = points_cam[:, 2]
    ok = z > 1e-3
    u = np.round(K[0, 0] * points_cam[ok, 0] / z[ok] + K[0, 2]).astype(int)
    v = np.round(K[1, 1] * points_cam[ok, 1] / z[ok] + K[1, 2]).astype(int)
    m = np.zeros(shape, bool)
    inside = (u >= 0) & (u < shape[1]) & (v >= 0) & (v < shape[0])
    m[v[inside], u[inside]] = True
    if spacing_m > 0 and ok.any():
        k = int(np.ceil(0.5 * K[0, 0] * spacing_m / np.median(z[ok])))
        if k > 0:  # closing, padded so that the image border does not erode a cut-off object
            m = ndimage.binary_closing(np.pad(m, k, mode="edge"), iterations=k)[k:-k, k:-k]
    return ndimage.binary_dilation(m, iterations=dilate) if dilate else m
