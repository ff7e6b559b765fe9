"""Static support on a plane: how far a body's centre of mass may move horizontally and leave it
resting where it is."""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull


def supported_offset(points: np.ndarray, p0: np.ndarray, h: np.ndarray, margin: float) -> np.ndarray:
    """The horizontal centre-of-mass offset ``h`` (2,) from ``p0`` (2,), shortened so that the
    centre of mass stays ``margin`` inside the convex hull of the support ``points`` (N, 2), the
    body's contacts with the plane: a body on a face keeps all of ``h`` that stays on the face;
    on a line of contacts (a cylinder on its side: the hull narrower than ``2 margin``, or too
    narrow to hold ``p0`` ``margin`` inside it) only the part along the line's principal axis,
    within its ends; none where ``p0`` is past them. Without points (nothing rests on the plane)
    ``h`` is returned unchanged."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    h = np.asarray(h, dtype=np.float64)
    if not len(pts):
        return h.copy()
    c = pts.mean(0)
    if len(pts) == 1:
        return np.zeros(2)
    _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
    a = (pts - c) @ vt.T  # in the support's principal axes
    x0, dh = (np.asarray(p0, dtype=np.float64) - c) @ vt.T, h @ vt.T
    if len(pts) >= 3 and np.ptp(a[:, 1]) >= 2.0 * margin:
        eq = ConvexHull(a).equations  # unit outward normals n, offsets b: n @ x + b <= 0 inside
        slack = -(eq[:, :2] @ x0 + eq[:, 2] + margin)
        if (slack >= 0.0).all():
            rate = eq[:, :2] @ dh
            out = rate > 0.0
            t = min(1.0, float((slack[out] / rate[out]).min())) if out.any() else 1.0
            return t * h
    # a line of contacts (or a strip too narrow to hold the centre of mass ``margin`` inside it
    # across): along it, within its ends
    lo, hi = a[:, 0].min() + margin, a[:, 0].max() - margin
    if not lo <= x0[0] <= hi:
        return np.zeros(2)
    along = np.clip(x0[0] + dh[0], lo, hi) - x0[0]
    return along * vt[0]
