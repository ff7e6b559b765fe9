"""Stage 5's backends: a parsed hand-object trajectory refined by the trained model (``model``), by
one constant translation of the hand (``offset``, the paper's "No PIOM (+Offset)"), or left as it
is (``off``: the stage does not run).

:func:`refine_with_model` runs PIOM on one trajectory: every frame comes out estimated (the
temporal transformer fills the frames the parse could not observe), so the refined trajectory is
valid throughout; the parse's own validity stays in the record's overlay of the parsed trajectory.
"""

from __future__ import annotations

import numpy as np
import torch

from gen2real.errors import Gen2RealError
from gen2real.piom.data import ObjectAsset, Poses, poses_batch
from gen2real.piom.modeling import PIOM, hand_points
from gen2real.trajectory import HandTrajectory, ObjectTrajectory


class RefineError(Gen2RealError, ValueError):
    """A trajectory PIOM cannot refine: no valid frame of the hand or of the object."""


def _check(hand: HandTrajectory, obj: ObjectTrajectory) -> None:
    if hand.frames != obj.frames:
        raise RefineError(f"the hand has {hand.frames} frames and the object {obj.frames}")
    if not hand.valid.any() or not obj.valid.any():
        raise RefineError(
            f"nothing to refine: the parse found the hand in {int(hand.valid.sum())} and the object in "
            f"{int(obj.valid.sum())} of {hand.frames} frames; the parse stage's PerceptionReport says why "
            "(an object hidden or out of view, a hand the segmenter missed)"
        )


def refine_with_model(
    hand: HandTrajectory, obj: ObjectTrajectory, model: PIOM, asset: ObjectAsset
) -> tuple[HandTrajectory, ObjectTrajectory]:
    """The trajectory refined by ``model`` (world frame in, world frame out).

    Raises:
        RefineError: no valid frame of the hand or of the object.
        FloatingPointError: the model returned a non-finite pose (a broken checkpoint).
    """
    _check(hand, obj)
    p = Poses.from_trajectories(hand, obj)
    T = p.frames
    valid = torch.as_tensor(np.stack([p.hand_valid, p.object_valid], 1))[None]
    with torch.no_grad():
        out = model(
            poses_batch([p], T),
            valid,
            torch.ones((1, T), dtype=torch.bool),
            torch.as_tensor(asset.points)[None],
            torch.as_tensor(asset.centres)[None],
        )
    arrays = {k: getattr(out, k)[0].double().numpy() for k in ("wrist_t", "wrist_R", "joints", "object_t", "object_R")}
    if not all(np.isfinite(a).all() for a in arrays.values()):
        raise FloatingPointError("PIOM returned a non-finite pose: the checkpoint is broken; retrain it")
    ones = np.ones(T, bool)
    refined = Poses(**arrays, hand_valid=ones, object_valid=ones, hand_scale=p.hand_scale, object_scale=p.object_scale)
    h, o = refined.trajectories(hand.fps, hand.frame)
    return (
        HandTrajectory(h.global_orient, h.transl, h.pose, h.keypoints, h.fps, h.frame, ones, hand.confidence, h.scale),
        ObjectTrajectory(o.T_object, o.fps, o.frame, ones, obj.fitness),
    )


def grasp_frame(hand: HandTrajectory, obj: ObjectTrajectory, lift_m: float = 0.01) -> int:
    """The frame of the grasp: the last frame before the object has risen ``lift_m`` above its first
    valid height; without a lift, the frame where the hand is most closed (the largest total flexion)."""
    z = obj.T_object[:, 2, 3]
    z0 = z[np.flatnonzero(obj.valid)[0]]
    risen = np.flatnonzero(obj.valid & (z > z0 + lift_m))
    if len(risen):
        return max(int(risen[0]) - 1, 0)
    flex = np.where(hand.valid, np.abs(hand.pose).sum(1), -np.inf)
    return int(np.argmax(flex))


def refine_with_offset(
    hand: HandTrajectory, obj: ObjectTrajectory, sdf, hand_model, contact_m: float = 0.0
) -> tuple[tuple[HandTrajectory, ObjectTrajectory], dict]:
    """The paper's "No PIOM (+Offset)": one constant translation of the whole hand trajectory that
    puts the hand in contact with the object at the grasp frame (:func:`grasp_frame`): its skin's
    nearest point ``contact_m`` from the surface, moved along the surface normal there (out of the
    object when the hand penetrates, toward it when it floats). The object is left as parsed.

    ``sdf``: the object's signed distance (object frame, torch); ``hand_model``: the hand model."""
    _check(hand, obj)
    f = grasp_frame(hand, obj)
    if not hand.valid[f]:
        f = int(np.flatnonzero(hand.valid)[np.abs(np.flatnonzero(hand.valid) - f).argmin()])
    p = Poses.from_trajectories(hand, obj).take(np.array([f]))
    pose = poses_batch([p], 1)
    pts = hand_points(hand_model, pose)[0, 0].double()  # (V, 3) world
    R = torch.as_tensor(obj.T_object[f, :3, :3])
    t = torch.as_tensor(obj.T_object[f, :3, 3])
    local = ((pts - t) @ R).float().requires_grad_(True)
    d = sdf(local)
    i = int(d.argmin())
    (grad,) = torch.autograd.grad(d[i], local)
    n = (R @ grad[i].double()).numpy()
    n = n / max(np.linalg.norm(n), 1e-9)
    depth = float(d[i].detach())
    shift = -(depth - contact_m) * n  # world frame, m
    moved = HandTrajectory(
        hand.global_orient,
        hand.transl + shift,
        hand.pose,
        hand.keypoints + shift,
        hand.fps,
        hand.frame,
        hand.valid,
        hand.confidence,
        hand.scale,
    )
    return (moved, obj), {
        "grasp_frame": f,
        "offset_m": shift.tolist(),
        "offset_mm": float(np.linalg.norm(shift) * 1e3),
        "signed_distance_mm_before": depth * 1e3,
    }
