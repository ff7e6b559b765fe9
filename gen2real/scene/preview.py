"""A picture of the first RGB-D frame: RGB beside a colour-mapped depth image."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def depth_colormap(depth: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 turbo colour map of depth, nearest in red; invalid pixels black."""
    from matplotlib import colormaps

    valid = depth > 0
    out = np.zeros((*depth.shape, 3), dtype=np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth[valid], [1, 70])  # the near scene, not the far floor
        norm = np.clip((depth - lo) / max(hi - lo, 1e-6), 0, 1)
        rgb = colormaps["turbo"](1.0 - norm)[..., :3]
        out[valid] = (rgb[valid] * 255).astype(np.uint8)
    return out


def save_rgbd_preview(rgb: np.ndarray, depth: np.ndarray, path: Path) -> None:
    from PIL import Image

    Image.fromarray(np.concatenate([rgb, depth_colormap(depth)], axis=1)).save(path, format="PNG")
