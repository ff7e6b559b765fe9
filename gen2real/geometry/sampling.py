"""Point sampling shared by the stages (open3d does the work)."""

from __future__ import annotations

import numpy as np


def farthest_point_indices(points: np.ndarray, k: int) -> np.ndarray:
    """(P, 3) → (k,) the indices of the cloud's farthest point sampling (open3d's, from point 0)."""
    from gen2real.open3d_serial import o3d

    pts = np.asarray(points, dtype=np.float64)
    k = min(k, len(pts))
    picked = np.asarray(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)).farthest_point_down_sample(k).points)
    return np.linalg.norm(picked[:, None] - pts[None], axis=-1).argmin(1)  # the same points: exact matches
