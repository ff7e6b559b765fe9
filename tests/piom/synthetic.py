"""Synthetic reach-grasp-lift sequences around a sphere: PIOM's tests need trajectories with the
shape of a demonstration (still object, approach, closing fingers, lift) in milliseconds."""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from gen2real.piom.data import ObjectAsset, Poses

RADIUS = 0.04  # m, the sphere's radius


def sphere_sdf(q: torch.Tensor) -> torch.Tensor:
    return q.norm(dim=-1) - RADIUS


def sphere_asset(n_points: int = 256, n_centres: int = 16, object_id: str = "sphere", seed: int = 0) -> ObjectAsset:
    from gen2real.geometry.sampling import farthest_point_indices

    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n_points, 3))
    p = (RADIUS * p / np.linalg.norm(p, axis=1, keepdims=True)).astype(np.float32)
    return ObjectAsset(object_id, p, p[farthest_point_indices(p, n_centres)], sphere_sdf)


def clean_sequence(rng: np.random.Generator, frames: int = 40) -> Poses:
    """The wrist comes down onto a sphere resting at a random spot, the fingers close, both lift."""
    s = np.linspace(0.0, 1.0, frames)
    centre = np.array([*rng.uniform(-0.05, 0.05, 2), RADIUS])
    yaw = rng.uniform(-np.pi, np.pi)
    # palm down above the sphere: wrist x (fingers) horizontal, z (back of the hand) up
    R = Rotation.from_euler("z", yaw).as_matrix() @ Rotation.from_euler("x", np.pi).as_matrix()
    grasp = centre + np.array([0.0, 0.0, RADIUS + 0.03]) - R @ np.array([0.07, 0.0, 0.0])
    start = grasp + np.array([*rng.normal(0, 0.03, 2), 0.12])
    approach = np.clip(s / 0.5, 0, 1)[:, None]
    approach = approach * approach * (3 - 2 * approach)
    lift = np.clip((s - 0.75) / 0.25, 0, 1)[:, None] * np.array([0.0, 0.0, 0.08])
    wrist_t = start + approach * (grasp - start) + lift
    close = np.clip((s - 0.5) / 0.25, 0, 1)[:, None]
    flexion = np.zeros(45)
    flexion[2::3] = rng.uniform(0.3, 0.7)  # about each joint's z
    joints = 0.05 + close * flexion[None]
    obj_t = centre[None] + lift
    n = frames
    return Poses(wrist_t, np.repeat(R[None], n, 0), joints, obj_t, np.repeat(np.eye(3)[None], n, 0),
                 np.ones(n, bool), np.ones(n, bool))  # fmt: skip
