"""Joint limits of the hand, as boxes on each joint's axis-angle in an anatomical frame.

For joint j the 3-vector ``L_j^T a_j`` (``a_j`` the joint's axis-angle in MANO's rest-aligned
frame) holds (twist about the bone, flexion toward the palm, abduction toward the thumb).
``L_j`` has columns (bone direction, flexion axis, back-of-hand normal) of the flat rest pose.
Ranges are typical active ranges of motion, slightly generous (radians).
"""

from __future__ import annotations

import numpy as np
import torch

from gen2real.hand.model import finger_direction
from gen2real.hand.topology import FINGER_ORDER, FINGERS

_RANGES = {
    # (twist lo, hi), (flex lo, hi), (abduction lo, hi) per joint of a finger, root to tip
    "finger": (
        ((-0.15, 0.15), (-0.35, 1.60), (-0.35, 0.35)),
        ((-0.05, 0.05), (0.00, 1.90), (-0.05, 0.05)),
        ((-0.05, 0.05), (-0.10, 1.40), (-0.05, 0.05)),
    ),
    "thumb": (
        ((-0.60, 0.60), (-0.50, 1.00), (-0.60, 0.90)),
        ((-0.20, 0.20), (-0.20, 1.00), (-0.25, 0.25)),
        ((-0.05, 0.05), (-0.25, 1.40), (-0.05, 0.05)),
    ),
}


def _frame(finger: str) -> np.ndarray:
    d = finger_direction(finger)
    z = np.array([0.0, 0.0, 1.0])
    z = z - (z @ d) * d
    z /= np.linalg.norm(z)
    y = np.cross(z, d)
    return np.stack([d, y, z], axis=1)


class JointLimits:
    """Box limits of the 15 hand joints; ``penalty`` is differentiable, ``clamp`` projects."""

    def __init__(self, dtype: torch.dtype = torch.float32, device=None):
        frames = np.zeros((15, 3, 3))
        lo = np.zeros((15, 3))
        hi = np.zeros((15, 3))
        for f in FINGER_ORDER:
            ranges = _RANGES["thumb" if f == "thumb" else "finger"]
            for k, j in enumerate(FINGERS[f][0]):
                frames[j - 1] = _frame(f)
                lo[j - 1] = [r[0] for r in ranges[k]]
                hi[j - 1] = [r[1] for r in ranges[k]]
        kw = {"dtype": dtype, "device": device}
        self.frames = torch.as_tensor(frames, **kw)  # (15, 3, 3)
        self.lo = torch.as_tensor(lo, **kw)
        self.hi = torch.as_tensor(hi, **kw)

    def to_local(self, pose: torch.Tensor) -> torch.Tensor:
        """(..., 45) MANO pose → (..., 15, 3) (twist, flexion, abduction) per joint."""
        a = pose.reshape(*pose.shape[:-1], 15, 3)
        return (self.frames.transpose(-1, -2) @ a[..., None])[..., 0]

    def from_local(self, local: torch.Tensor) -> torch.Tensor:
        """(..., 15, 3) anatomical angles → (..., 45) MANO pose."""
        a = (self.frames @ local[..., None])[..., 0]
        return a.reshape(*local.shape[:-2], 45)

    def violation(self, pose: torch.Tensor) -> torch.Tensor:
        """(..., 15, 3) radians outside the box (0 inside)."""
        loc = self.to_local(pose)
        return torch.relu(self.lo - loc) + torch.relu(loc - self.hi)

    def penalty(self, pose: torch.Tensor) -> torch.Tensor:
        """(...,) sum of squared violations."""
        return (self.violation(pose) ** 2).sum(dim=(-1, -2))

    def clamp(self, pose: torch.Tensor) -> torch.Tensor:
        """The nearest pose inside the limits (per-joint box projection in the local frame)."""
        return self.from_local(torch.maximum(torch.minimum(self.to_local(pose), self.hi), self.lo))

    def flexion_pose(self, amount: float | torch.Tensor, batch: tuple[int, ...] = ()) -> torch.Tensor:
        """A MANO pose flexing every joint to ``amount`` (0..1) of its flexion range."""
        local = torch.zeros((*batch, 15, 3), dtype=self.lo.dtype, device=self.lo.device)
        amount = torch.as_tensor(amount, dtype=self.lo.dtype, device=self.lo.device)
        local[..., 1] = torch.clamp(self.lo[:, 1], min=0.0) + amount[..., None] * (
            self.hi[:, 1] - torch.clamp(self.lo[:, 1], min=0.0)
        )
        return self.from_local(local)
