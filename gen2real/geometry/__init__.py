"""Rigid transforms and pinhole camera geometry (numpy; rotations through scipy)."""

from gen2real.geometry.camera import backproject, intrinsics_from_fovy, look_at_optical
from gen2real.geometry.transforms import make_transform, transform_points, yaw_transform

__all__ = [
    "backproject",
    "intrinsics_from_fovy",
    "look_at_optical",
    "make_transform",
    "transform_points",
    "yaw_transform",
]
