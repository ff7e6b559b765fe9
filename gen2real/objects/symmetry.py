"""Rotational symmetry of an object's mesh: is it a body of revolution, about its upright axis
or about its long (or flat) axis?

A can, a bowl, a cup or a ball looks the same from every side, so the spin about its axis is
not observable: a parse registers each frame's mesh in any of the equivalent poses, and the
object reference of a can standing still on the table turned 48 degrees back and forth (the
parsed master chef can). Where the object is such a body, the control task drops that spin from
the reference and its rotation errors (:func:`gen2real.control.success.step_errors`, the reward)
count only the axis's tilt: the geodesic angle minimised over the spins about it. A marker lying
on the table is such a body about its long axis (:func:`body_axis`), its spin as unseen.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

#: spins (deg) the surface must map onto itself under, about the axis through its samples' centre
TEST_ANGLES_DEG = (30.0, 45.0, 90.0, 135.0, 180.0)


def revolution_axis(mesh: trimesh.Trimesh, up=(0.0, 0.0, 1.0), tol_m: float = 0.004, samples: int = 4000,
                    quantile: float = 0.95, seed: int = 0) -> np.ndarray | None:  # fmt: skip
    """The unit axis (object frame) ``up`` when ``mesh`` is a body of revolution about it
    (through the centre of its surface samples): every spin of :data:`TEST_ANGLES_DEG` puts
    ``quantile`` of the samples within ``tol_m`` of the surface. ``None`` otherwise (a mug's
    handle, a box, a bottle with a flat side)."""
    up = np.asarray(up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    P, _ = trimesh.sample.sample_surface(mesh, samples * 4, seed=seed)
    tree = cKDTree(P)
    rng = np.random.default_rng(seed)
    Q = P[rng.choice(len(P), size=min(samples, len(P)), replace=False)]
    c = P.mean(0)
    for ang in TEST_ANGLES_DEG:
        spun = Rotation.from_rotvec(np.radians(ang) * up).apply(Q - c) + c
        d, _ = tree.query(spun)
        if float(np.quantile(d, quantile)) > tol_m:
            return None
    return up


#: a principal moment this much (relative) apart from both others marks a candidate axis of revolution
DISTINCT_MOMENT = 0.1


def body_axis(mesh: trimesh.Trimesh, up=(0.0, 0.0, 1.0), **kw) -> np.ndarray | None:
    """The axis (object frame) ``mesh`` is a body of revolution about: ``up`` when it is one
    (:func:`revolution_axis`), else a principal axis of inertia whose moment stands apart from
    the other two (a long marker's, a flat plate's), when the mesh is one about it. ``None`` for
    none, and for a ball-like mesh whose three moments agree (every axis would do, and its
    rotation is not observable at all: it is left to the ordinary rotation error)."""
    a = revolution_axis(mesh, up, **kw)
    if a is not None:
        return a
    w, V = np.linalg.eigh(np.asarray(mesh.moment_inertia, dtype=np.float64))
    for k in range(3):
        rest = [w[j] for j in range(3) if j != k]
        if all(abs(w[k] - x) > DISTINCT_MOMENT * max(abs(w[k]), abs(x), 1e-12) for x in rest):
            a = revolution_axis(mesh, V[:, k], **kw)
            if a is not None:
                return a
    return None


def spin_free(R: np.ndarray, R0: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Rotations ``R`` (..., 3, 3) with their spin about the object's ``axis`` (object frame)
    replaced by that of ``R0``: the smallest rotation taking ``R0 @ axis`` onto ``R @ axis``,
    applied to ``R0``."""
    R = np.asarray(R, dtype=np.float64)
    a0 = R0 @ axis
    a = R @ axis
    flat = a.reshape(-1, 3)
    out = np.empty((len(flat), 3, 3))
    for i, v in enumerate(flat):
        swing, _ = Rotation.align_vectors([v], [a0])
        out[i] = swing.as_matrix() @ R0
    return out.reshape(R.shape)


def axis_angle(Ra: np.ndarray, Rb: np.ndarray, axis: np.ndarray) -> float:
    """Radians between ``Ra @ axis`` and ``Rb @ axis``: the geodesic angle between two poses of
    a body of revolution, minimised over its spins."""
    c = float((Ra @ axis) @ (Rb @ axis))
    return float(np.arccos(np.clip(c, -1.0, 1.0)))
