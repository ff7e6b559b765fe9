"""Named parts of any object, from its mesh: every surface sample gets one part.

The object's **upright frame** is the mesh frame (z up, as scanned), or, for a scan lying on its
side, the frame whose up axis is ``upright`` in ``configs/objects.yaml`` (the power drill stands on
its battery with the mesh's +y up). In it, from the surface samples (points and normals):

* **long** objects (lying, height under ``LONG_RATIO`` of their longest horizontal extent, and
  elongated, that extent ``ELONGATED`` times the shortest: the banana, a marker): ``middle`` (the
  central band along the principal horizontal axis) and ``end`` (the two ends).
* **upright** objects: ``bottom`` (the lowest ``BOTTOM`` of the height), then
  - **open** ones (looking down the middle, the first surface lies far below the top: mugs,
    bowls, cups): ``rim`` (the top ``RIM`` of the height);
  - **bottles** (a body of even cross-section, within 30 %, whose top narrows under
    ``NECK_WIDTH`` of the body's: not a ball; and ``BOTTLE_TALL`` times taller than wide: not a
    flat box, a sponge or a clamp):
    ``cap`` (the top ``CAP`` of the height) and ``neck`` below it, from where the cross-section
    stays under ``NECK_TAPER`` of the body's;
  - the rest: ``top`` (the top ``TOP`` of the height);
  and ``body`` between; where the cross-section has a **waist** under the top (narrower than
  ``WAIST_WIDTH`` of the top's: a drill's grip) the body is ``handle``; and a **protrusion** of
  the body out of its fitted circle by more than ``PROTRUSION_M``, on one side (a mug's loop, not
  a box's corners), is ``handle`` too.

Each part has names and synonyms (:data:`SYNONYMS`). The six paper objects' hand-written boxes
(``configs/grasps.yaml``) are the answer key of ``tests/objects/test_parts.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

LONG_RATIO = 0.45
ELONGATED = 1.5
BOTTOM = 0.10
TOP = 0.35
RIM = 0.15
NECK_WIDTH = 0.6
WAIST_WIDTH = 0.7
PROTRUSION_M = 0.003
CAP = 0.20
NECK_TAPER = 0.8
BOTTLE_TALL = 1.2
SLICES = 24

#: each computed part's names: the first is its name, the rest what instructions call it
SYNONYMS: dict[str, tuple[str, ...]] = {
    "top": ("top", "upper part", "head", "above", "upper", "lid"),
    "bottom": ("bottom", "base", "underside", "foot"),
    "body": ("body", "side", "sides", "around", "outside", "wall", "middle"),
    "middle": ("middle", "center", "centre", "body"),
    "end": ("end", "ends", "tip", "extremity"),
    "handle": ("handle", "grip", "loop", "ear"),
    "cap": ("cap", "lid", "nozzle", "spout", "top"),
    "neck": ("neck", "shoulder"),
    "rim": ("rim", "opening", "lip", "mouth", "edge"),
}


@dataclass(frozen=True)
class ObjectParts:
    """Surface samples of an object (object frame) and the part each belongs to."""

    points: np.ndarray  # (N, 3) object frame
    normals: np.ndarray  # (N, 3)
    labels: np.ndarray  # (N,) part name per sample
    shape: str  # long | open | bottle | upright
    up: np.ndarray  # (3,) the object frame's up axis

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(sorted(set(self.labels.tolist())))

    def mask(self, part: str) -> np.ndarray:
        """(N,) which samples are ``part`` (its name or any synonym)."""
        hits = [p for p in (part, *SYNONYMS) if p in self.names and (p == part or part in SYNONYMS[p])]
        if not hits:
            raise KeyError(f"no part called {part!r} on this object; it has {', '.join(self.names)}")
        return np.isin(self.labels, hits[:1])

    def contains(self, part: str, points: np.ndarray, radius: float = 0.01) -> np.ndarray:
        """(M,) which object-frame ``points`` lie on ``part``: their nearest surface sample (within
        ``radius``) is one of its samples."""
        from scipy.spatial import cKDTree

        d, i = cKDTree(self.points).query(np.asarray(points, dtype=float).reshape(-1, 3))
        return (d <= radius) & self.mask(part)[i]


def _up_frame(up) -> np.ndarray:
    """A rotation (3, 3) whose third row is ``up``: object coordinates -> upright coordinates."""
    z = np.asarray(up, dtype=float)
    z = z / np.linalg.norm(z)
    x = np.cross([0.0, 1.0, 0.0] if abs(z[1]) < 0.9 else [1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z])


def _circle(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """A robust circle through horizontal points: least squares, then again on the points within
    the median residual's band (a handle's points leave the fit)."""
    keep = np.ones(len(xy), dtype=bool)
    c, r = xy.mean(0), 0.0
    for _ in range(4):
        p = xy[keep]
        A = np.column_stack([2 * p, np.ones(len(p))])
        sol, *_ = np.linalg.lstsq(A, (p**2).sum(1), rcond=None)
        c = sol[:2]
        r = float(np.sqrt(max(sol[2] + c @ c, 1e-12)))
        res = np.abs(np.linalg.norm(xy - c, axis=1) - r)
        keep = res <= max(2.0 * np.median(res[keep]), 1e-4)
    return c, r


def _is_open(xy: np.ndarray, h: np.ndarray, centre: np.ndarray, r: float, h_max: float, H: float) -> bool:
    """Looking straight down the middle, the first surface is far below the top: an opening (the
    highest sample within half the body's radius of its axis lies under ``h_max - 0.3 H``)."""
    column = np.linalg.norm(xy - centre, axis=1) < 0.5 * r
    return bool(column.any()) and float(h[column].max()) < h_max - 0.3 * H


def compute_parts(mesh: trimesh.Trimesh, up=(0.0, 0.0, 1.0), samples: int = 6000, seed: int = 0) -> ObjectParts:
    """The named parts of ``mesh`` (object frame, metres) with ``up`` its upright axis (see the
    module docstring)."""
    pts, face = trimesh.sample.sample_surface(mesh, samples, seed=seed)
    nrm = mesh.face_normals[face]
    R = _up_frame(up)
    q = pts @ R.T  # upright coordinates
    h = q[:, 2]
    h_min, h_max = float(h.min()), float(h.max())
    H = h_max - h_min
    xy = q[:, :2]
    ext = xy.max(0) - xy.min(0)
    labels = np.full(len(q), "body", dtype=object)
    long = float(ext.max()) > H / LONG_RATIO and ext.max() >= ELONGATED * ext.min()
    if long:  # lying long: parts along its principal horizontal axis
        c = xy.mean(0)
        _, _, vt = np.linalg.svd(xy - c, full_matrices=False)
        t = (xy - c) @ vt[0]
        mid = 0.5 * (t.min() + t.max())
        half = 0.5 * (t.max() - t.min())
        labels[:] = np.where(np.abs(t - mid) <= 0.45 * half, "middle", "end")
        return ObjectParts(pts, nrm, labels.astype(str), "long", R[2])
    rel = (h - h_min) / H
    edges = np.linspace(0.0, 1.0, SLICES + 1)
    band = np.clip(np.digitize(rel, edges) - 1, 0, SLICES - 1)
    centres = np.array([xy[band == k].mean(0) if np.any(band == k) else xy.mean(0) for k in range(SLICES)])
    width = np.array([np.linalg.norm(xy[band == k] - centres[k], axis=1).max() if np.any(band == k) else 0.0
                      for k in range(SLICES)])  # fmt: skip
    body_slices = slice(int(BOTTOM * SLICES), int((1.0 - TOP) * SLICES))
    body_width = float(np.median(width[body_slices]))
    side = np.abs(nrm @ R[2]) < 0.5  # normals across the up axis: the lateral wall
    c, r = _circle(xy[(rel > BOTTOM) & (rel < 1.0 - TOP) & side])
    shape = "upright"
    labels[rel <= BOTTOM] = "bottom"
    narrow = np.nonzero(width < NECK_WIDTH * body_width)[0]
    narrow = narrow[narrow >= SLICES // 2]
    if _is_open(xy, h, c, r, h_max, H):
        shape = "open"
        labels[rel >= 1.0 - RIM] = "rim"
    elif (
        len(narrow)
        and np.all(np.diff(narrow) == 1)
        and narrow[-1] == SLICES - 1
        and np.ptp(width[body_slices.start : int(0.6 * SLICES)]) < 0.3 * body_width
        and BOTTLE_TALL * 2.0 * body_width <= H
    ):  # a cylinder's body (no ball), standing taller than wide (no flat box, sponge or clamp)
        shape = "bottle"
        cap_from = 1.0 - CAP
        # the neck: from where every slice above stays under NECK_TAPER of the body's width
        below = [k for k in range(SLICES // 2, SLICES) if width[k:].max() < NECK_TAPER * body_width]
        neck_from = edges[below[0]] if below else cap_from
        labels[(rel >= neck_from) & (rel < cap_from)] = "neck"
        labels[rel >= cap_from] = "cap"
    else:
        labels[rel >= 1.0 - TOP] = "top"
        top_width = float(np.median(width[int((1.0 - TOP) * SLICES) :]))
        waist = [k for k in range(body_slices.start, body_slices.stop) if width[k] < WAIST_WIDTH * top_width]
        if waist and top_width > 1.3 * body_width:  # a grip under a wide head (a drill)
            labels[(labels == "body")] = "handle"
    radial = np.linalg.norm(xy - c, axis=1)
    protrudes = (radial > r + PROTRUSION_M) & (labels == "body") & (radial < r + 0.1)
    if protrudes.mean() > 0.02:  # a loop out of the body (a mug's): on one side, not a box's corners
        d = xy[protrudes] - c
        spread = np.linalg.norm((d / np.linalg.norm(d, axis=1, keepdims=True)).mean(0))
        if spread > 0.8:
            labels[protrudes] = "handle"
    return ObjectParts(pts, nrm, labels.astype(str), shape, R[2])


def object_parts(object_id: str, catalog=None, samples: int = 6000) -> ObjectParts:
    """The computed parts of a catalogue object, in its upright frame (``configs/objects.yaml``)."""
    from gen2real.objects.catalog import ObjectCatalog

    info = (catalog or ObjectCatalog()).get(object_id)
    return compute_parts(info.load_mesh(), info.upright, samples=samples)
