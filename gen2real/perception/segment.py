"""Per-frame segmentation of the hand and the object from colour and depth.

* **Table plane:** the dominant plane of the frame's cloud (open3d RANSAC), oriented so its
  normal points toward the camera; heights are signed distances above it.
* **Hand:** skin-coloured pixels (red > green > blue with a warm chroma, bright enough) with valid
  depth, cleaned by a morphological opening and kept as the largest connected component plus
  any piece a tenth its size or more.
* **Object:** pixels standing ``min_height`` above the table, not skin and not within
  ``skin_margin_px`` of skin (depth edges between hand and table blur into "flying" pixels),
  eroded once; the connected components overlapping a prior (the previous frame's projected
  object) or, without a prior, the largest, with every large component listed as a candidate:
  static props stand on the table too, and the object tracker picks among them the one the
  known mesh registers to best. The tracker then gates the object's points by the posed mesh.
* **Colour pieces** (:func:`colour_pieces`): an object lying against a prop in the image (the
  Windex bottle's sprayer before the green cylinder) makes one above-table component of both;
  cut along the edges of chromaticity (colour with the brightness divided out, so shading on one
  surface is no edge), it comes apart: the tracker tries the pieces as candidates too, and once it
  follows the object, a piece mostly outside its prior (the previous pose's silhouette) is cut off.

Pure numpy / scipy / open3d: no Prefect, no GroundTruth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from gen2real.geometry.camera import backproject


@dataclass(frozen=True)
class Plane:
    """``n · p + d = 0`` in the camera frame, ``n`` unit, pointing toward the camera."""

    normal: np.ndarray
    d: float

    def height(self, points: np.ndarray) -> np.ndarray:
        return points @ self.normal + self.d


@dataclass(frozen=True)
class FrameMasks:
    hand: np.ndarray  # (H, W) bool
    object: np.ndarray  # (H, W) bool
    background: np.ndarray  # (H, W) bool: neither, away from both (for camera-motion estimation)
    plane: Plane
    height: np.ndarray  # (H, W) float32 metres above the table (0 where depth is missing)
    candidates: tuple[
        np.ndarray, ...
    ] = ()  # without a prior: every large above-table component, largest first, then their colour pieces


def skin_mask(rgb: np.ndarray, min_chroma: float = 0.18, min_red: int = 60) -> np.ndarray:
    """Warm, skin-like pixels: ``r > g > b`` and ``(r - b) / r > min_chroma``."""
    x = rgb.astype(np.float32)
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    return (r > g) & (g > b) & ((r - b) / np.maximum(r, 1.0) > min_chroma) & (r > min_red)


def fit_table_plane(points: np.ndarray, threshold: float = 0.006, seed: int = 0) -> Plane:
    """The dominant plane of a camera-frame cloud, normal toward the camera (origin)."""
    from gen2real.open3d_serial import o3d

    if len(points) < 100:
        raise ValueError(f"only {len(points)} valid depth points: cannot find the table plane")
    rng = np.random.default_rng(seed)
    pts = points[rng.choice(len(points), min(len(points), 20000), replace=False)]
    o3d.utility.random.seed(seed)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    (a, b, c, d), _ = cloud.segment_plane(threshold, 3, 200)
    n = np.array([a, b, c])
    k = np.linalg.norm(n)
    n, d = n / k, d / k
    # refined by weighted least squares (Tukey weights, iterated to convergence): open3d's RANSAC
    # returns a slightly different plane from call to call on noisy depth, whatever the seed
    # (measured: 0.3° apart, enough to change which pixels stand above the table); from any
    # start that close, the refinement converges to the same plane
    for _ in range(50):
        r = (pts @ n + d) / (2 * threshold)
        w = np.where(np.abs(r) < 1, (1 - r**2) ** 2, 0.0)
        centre = (w[:, None] * pts).sum(0) / w.sum()
        q = (pts - centre) * np.sqrt(w)[:, None]
        n_new = np.linalg.svd(q, full_matrices=False)[2][2]
        n_new = n_new if n_new @ n > 0 else -n_new
        done = np.abs(n_new - n).max() < 1e-12
        n, d = n_new, -float(n_new @ centre)
        if done:
            break
    if d < 0:  # the camera (origin) must be on the positive side
        n, d = -n, -d
    return Plane(n, float(d))


#: the chromaticity step between neighbouring pixels that is a colour edge (a grey object's shading
#: stays under 0.01; its outline against the green prop is 0.07 to 0.15)
COLOUR_EDGE = 0.04


#: a colour piece of the object's component stays the object's when this share of it lies in the
#: prior (the previous frame's silhouette, dilated): a textured object's pieces all do, a prop's not
PRIOR_SHARE = 0.5


def colour_pieces(
    rgb: np.ndarray, mask: np.ndarray, min_pixels: int, edge: float = COLOUR_EDGE
) -> tuple[np.ndarray, ...]:
    """The pieces of ``mask`` cut along colour edges (a chromaticity step over ``edge`` between
    neighbours), each of at least ``min_pixels`` and with the edge's pixels beside it (so pieces
    next to each other share a pixel's band); ``()`` when it does not come apart in two or more."""
    x = rgb.astype(np.float32)
    c = x / np.maximum(x.sum(-1, keepdims=True), 1.0)
    step = np.zeros(mask.shape, np.float32)
    dx = np.linalg.norm(c[:, 1:] - c[:, :-1], axis=-1)
    dy = np.linalg.norm(c[1:] - c[:-1], axis=-1)
    for view, d in ((step[:, 1:], dx), (step[:, :-1], dx), (step[1:], dy), (step[:-1], dy)):
        np.maximum(view, d, out=view)
    lab, n = ndimage.label(mask & (step <= edge))
    if n < 2:
        return ()
    sizes = np.asarray(ndimage.sum(mask, lab, index=np.arange(1, n + 1)))
    big = [k + 1 for k in np.argsort(-sizes) if sizes[k] >= min_pixels]
    if len(big) < 2:
        return ()
    return tuple(mask & ndimage.binary_dilation(lab == k, iterations=1) for k in big)  # the edge's pixels back


def _main_parts(mask: np.ndarray, fraction: float = 0.1) -> np.ndarray:
    """The largest component and every other at least ``fraction`` of its size (an object in
    front of the hand splits it into pieces)."""
    lab, n = ndimage.label(mask)
    if n == 0:
        return mask
    sizes = np.asarray(ndimage.sum(mask, lab, index=np.arange(1, n + 1)))
    return np.isin(lab, 1 + np.flatnonzero(sizes >= fraction * sizes.max()))


def _nearest_component(mask: np.ndarray, prior: np.ndarray | None, min_pixels: int) -> np.ndarray:
    lab, n = ndimage.label(mask)
    if n == 0:
        return mask
    idx = np.arange(1, n + 1)
    sizes = np.asarray(ndimage.sum(mask, lab, index=idx))
    big = sizes >= min_pixels
    if not big.any():
        return np.zeros_like(mask)
    if prior is None or not prior.any():
        return lab == idx[np.argmax(np.where(big, sizes, -1))]
    overlap = np.asarray(ndimage.sum(prior, lab, index=idx))
    keep = big & (overlap > 0)
    if not keep.any():  # nothing overlaps the prior: the largest big component near it
        cy, cx = np.argwhere(prior).mean(0)
        cent = np.asarray(ndimage.center_of_mass(mask, lab, idx))
        dist = np.hypot(cent[:, 0] - cy, cent[:, 1] - cx)
        return lab == idx[np.argmin(np.where(big, dist, np.inf))]
    return np.isin(lab, idx[keep])


def segment_frame(
    rgb: np.ndarray,
    depth: np.ndarray,
    K: np.ndarray,
    *,
    min_height: float = 0.008,
    skin_margin_px: int = 2,
    min_hand_pixels: int = 30,
    min_object_pixels: int = 30,
    object_prior: np.ndarray | None = None,
    plane: Plane | None = None,
    seed: int = 0,
    max_candidates: int = 6,
) -> FrameMasks:
    """Hand, object and background masks of one RGB-D frame (see the module docstring)."""
    valid = depth > 0
    if valid.sum() < 100:
        raise ValueError("the depth map is empty (fewer than 100 valid pixels)")
    pts = backproject(depth, K)
    if plane is None:
        plane = fit_table_plane(pts, seed=seed)
    height = np.zeros(depth.shape, np.float32)
    height[valid] = plane.height(pts)
    skin = skin_mask(rgb) & valid
    skin = ndimage.binary_opening(skin, iterations=1)
    hand = _main_parts(skin) if skin.sum() >= min_hand_pixels else np.zeros_like(skin)
    if hand.sum() < min_hand_pixels:
        hand = np.zeros_like(skin)
    near_skin = ndimage.binary_dilation(skin, iterations=skin_margin_px) if skin.any() else skin
    above = valid & (height > min_height) & ~near_skin
    above = ndimage.binary_erosion(above, iterations=1)
    obj = _nearest_component(above, object_prior, min_object_pixels)
    if object_prior is not None and object_prior.any():  # a prop the object touches in the image: cut it off
        pieces = colour_pieces(rgb, obj, min_object_pixels)
        inside = [p for p in pieces if (p & object_prior).sum() >= PRIOR_SHARE * p.sum()]
        if inside:
            obj = obj & ndimage.binary_dilation(np.logical_or.reduce(inside), iterations=1)
    candidates: tuple[np.ndarray, ...] = ()
    if object_prior is None:
        lab, n = ndimage.label(above)
        sizes = np.asarray(ndimage.sum(above, lab, index=np.arange(1, n + 1))) if n else np.zeros(0)
        order = [k for k in np.argsort(-sizes) if sizes[k] >= min_object_pixels][:max_candidates]
        candidates = tuple(lab == k + 1 for k in order)
        pieces = [p for comp in candidates for p in colour_pieces(rgb, comp, min_object_pixels)]
        candidates = (*candidates, *pieces[:max_candidates])
    background = valid & ~ndimage.binary_dilation(skin | obj, iterations=4)
    return FrameMasks(hand=hand, object=obj, background=background, plane=plane, height=height,
                      candidates=candidates)  # fmt: skip
