"""Signed distance of an object for optimization: a grid sampled from the convex parts
(watertight by construction, so the sign is right even where the YCB mesh has holes),
trilinearly interpolated in torch (differentiable in the query points)."""

from __future__ import annotations

import numpy as np
import torch


def convex_parts_sdf(parts, points: np.ndarray) -> np.ndarray:
    """Exact signed distance (metres, < 0 inside) of ``points`` (N, 3) to the union of ``parts``."""
    from gen2real.open3d_serial import o3d

    q = o3d.core.Tensor(np.asarray(points, dtype=np.float32))
    out = np.full(len(points), np.inf, dtype=np.float64)
    for v, f in parts:
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(np.asarray(v, np.float32)), o3d.core.Tensor(np.asarray(f, np.uint32)))
        out = np.minimum(out, scene.compute_signed_distance(q).numpy())
    return out


class GridSDF:
    """A signed-distance grid over the parts' bounding box plus ``margin``.

    Args:
        parts: convex parts ``(vertices (V, 3), faces (F, 3))`` in the object frame.
        spacing: grid step (metres).
        margin: padding around the parts' bounds (metres).
    """

    def __init__(self, parts, spacing: float = 0.0025, margin: float = 0.04, dtype=torch.float32):
        verts = np.concatenate([np.asarray(v) for v, _ in parts])
        self.lo = verts.min(axis=0) - margin
        self.hi = verts.max(axis=0) + margin
        n = np.ceil((self.hi - self.lo) / spacing).astype(int) + 1
        self.hi = self.lo + (n - 1) * spacing
        axes = [np.linspace(self.lo[i], self.hi[i], n[i]) for i in range(3)]
        X, Y, Z = np.meshgrid(*axes, indexing="ij")
        values = convex_parts_sdf(parts, np.stack([X, Y, Z], axis=-1).reshape(-1, 3)).reshape(n)
        # grid_sample wants (N, C, D, H, W) with the last grid coordinate indexing W: store z, y, x
        self.values = torch.as_tensor(values.transpose(2, 1, 0)[None, None].copy(), dtype=dtype)
        self._lo = torch.as_tensor(self.lo, dtype=dtype)
        self._hi = torch.as_tensor(self.hi, dtype=dtype)

    @classmethod
    def from_grid(cls, values: np.ndarray, lo: np.ndarray, hi: np.ndarray, dtype=torch.float32) -> GridSDF:
        """The grid :meth:`to_grid` gave: ``values`` (nx, ny, nz) over the box ``lo``..``hi``."""
        self = cls.__new__(cls)
        self.lo, self.hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
        self.values = torch.as_tensor(np.asarray(values).transpose(2, 1, 0)[None, None].copy(), dtype=dtype)
        self._lo = torch.as_tensor(self.lo, dtype=dtype)
        self._hi = torch.as_tensor(self.hi, dtype=dtype)
        return self

    def to_grid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(values (nx, ny, nz) float32, lo (3,), hi (3,))``: what :meth:`from_grid` takes."""
        return self.values[0, 0].numpy().transpose(2, 1, 0).astype(np.float32), self.lo.copy(), self.hi.copy()

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """Signed distance (...,) at ``points`` (..., 3); beyond the grid, the nearest border value
        plus the distance to the grid box (a lower bound, always positive out there)."""
        shape = points.shape[:-1]
        p = points.reshape(1, -1, 1, 1, 3).to(self.values.dtype)
        g = 2.0 * (p - self._lo) / (self._hi - self._lo) - 1.0
        v = torch.nn.functional.grid_sample(self.values, g, mode="bilinear", padding_mode="border", align_corners=True)
        outside = (torch.relu(self._lo - p) + torch.relu(p - self._hi)).norm(dim=-1)
        return (v.reshape(-1) + outside.reshape(-1)).reshape(shape).to(points.dtype)
