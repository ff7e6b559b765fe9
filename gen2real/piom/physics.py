"""PIOM's physics step: the refined hand moved out of the object it penetrates.

The network is trained with the paper's penetration loss, but its residuals are small corrections
of a parsed trajectory and a skin point a few millimetres inside the object costs the loss little
(it is a mean over every skin point and frame). What a physics simulator and a retargeted robot
hand need is a hand that touches the surface and does not cross it. This step does that after the
network with one translation per frame; the hand's rotation and joint angles stay the network's:

* each skin point's signed distance ``d`` and outward normal ``n`` come from the object's
  signed-distance grid under the frame's object pose (the grid's gradient, by autograd);
* the translations ``Δ_t`` of all frames minimise, by Gauss-Newton steps (``iterations``),
  ``Σ_t mean_{v inside} (n_v·Δ_t − (margin − d_v))² + smoothness Σ_t |Δ_{t-1} − 2Δ_t + Δ_{t+1}|²
  + damping Σ_t |Δ_t|²``: each frame's points closer than ``margin`` to the inside are pushed out
  along their normals; the second differences keep the correction free of jerk (a jump at the
  contact's onset would be jerk the truth does not have); the damping leaves a frame whose skin is
  outside where it is. Each step's normal equations are banded (two frames of three coordinates).
* no frame moves more than ``max_shift_m``.

Fingers that penetrate opposite faces (a handle through the grip) cannot all be freed by one
translation; what is left is reported (``depth_after_mm``) rather than hidden.

After the translation, the contacts the parse saw are kept (:func:`keep_contact`): where a finger's
distal segment touches the object in the parsed trajectory (within ``contact_m``) and the refined
finger is more than ``release_m`` farther off, that finger curls (its joints' flexion a fraction of
the way to their anatomical limits, a grid of ``contact_steps``) until its distal segment is
closest to the surface, the fractions held and ramped over ``contact_window`` frames either side.
A grasp holds with the fingers that touch; a finger the network lifts off a handle the depth showed
it on is a grasp lost. Curling, not the parse's own angles: the parse's wrist is not the refined
one, and on the drill its angles put the lifted fingers back only to 4-10 mm off the handle.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch

from gen2real.hand.topology import FINGER_ORDER, FINGERS
from gen2real.trajectory import HandTrajectory, ObjectTrajectory


@dataclass(frozen=True)
class Depenetration:
    """What :func:`depenetrate` did: the world translation of the hand per frame (T, 3) m, and the
    mean over frames of the deepest skin point inside the object before and after (mm)."""

    translation: np.ndarray
    depth_before_mm: float
    depth_after_mm: float

    def summary(self) -> dict[str, float]:
        moved = np.linalg.norm(self.translation, axis=1)
        return {
            "depenetration_depth_before_mm": self.depth_before_mm,
            "depenetration_depth_after_mm": self.depth_after_mm,
            "depenetration_mean_shift_mm": float(moved.mean() * 1e3),
            "depenetration_max_shift_mm": float(moved.max(initial=0.0) * 1e3),
        }


def skin_points(hand: HandTrajectory, hand_model, pose: np.ndarray | None = None) -> torch.Tensor:
    """(T, V, 3) float64: the hand model's skin points under each frame's pose (``hand.frame``);
    ``pose`` (T, 45) in place of ``hand.pose`` when given."""
    from gen2real.hand import HandShape

    dt = hand_model.dtype
    n = hand.frames
    shape = HandShape(torch.full((n,), hand.scale, dtype=dt), torch.ones((n, 5), dtype=dt))
    with torch.no_grad():
        out = hand_model(
            torch.as_tensor(hand.global_orient, dtype=dt),
            torch.as_tensor(hand.pose if pose is None else pose, dtype=dt),
            torch.as_tensor(hand.transl, dtype=dt),
            shape=shape,
        )
    return out.points.double()


def _object_distances(points: torch.Tensor, obj: ObjectTrajectory, sdf) -> np.ndarray:
    """(T, V) signed distance (m, < 0 inside) of world ``points`` (T, V, 3) to ``obj`` per frame."""
    R = torch.as_tensor(obj.T_object[:, :3, :3])
    t = torch.as_tensor(obj.T_object[:, :3, 3])
    local = ((points - t[:, None]) @ R).float()
    with torch.no_grad():
        return sdf(local).double().numpy()


def distal_distances(points: torch.Tensor, obj: ObjectTrajectory, sdf, hand_model) -> np.ndarray:
    """(T, 5) m, per finger (thumb..little), the signed distance of its distal segment's nearest skin
    point to the object (< 0: inside)."""
    d = _object_distances(points, obj, sdf)
    cap = hand_model.point_capsule.numpy()
    return np.stack([d[:, cap == 3 * f + 2].min(1) for f in range(len(FINGER_ORDER))], 1)


def _finger_columns(finger: int) -> list[int]:
    """The columns of the 45-D pose that hold ``finger``'s (FINGER_ORDER index) three joints."""
    return [3 * (j - 1) + k for j in FINGERS[FINGER_ORDER[finger]][0] for k in range(3)]


def _closing(pose: np.ndarray) -> np.ndarray:
    """(T, 45) the change of ``pose`` that takes every joint's flexion to its anatomical limit
    (:class:`~gen2real.hand.limits.JointLimits`; twist and abduction unchanged, a joint already past
    the limit unchanged): ``pose + s · closing`` curls the fingers a fraction ``s`` of their way
    closed."""
    from gen2real.hand.limits import JointLimits

    limits = JointLimits(dtype=torch.float64)
    local = limits.to_local(torch.as_tensor(pose, dtype=torch.float64))
    step = torch.zeros_like(local)
    step[..., 1] = (limits.hi[:, 1] - local[..., 1]).clamp_min(0.0)
    return limits.from_local(step).numpy()


def _first_touch(d: np.ndarray) -> np.ndarray:
    """(T, F) index into the grid of fractions: where a curling finger first touches the surface.
    ``d`` (K, T, F): its distance at each fraction. The grid point at or just before the first one
    inside, whichever is nearer the surface (a finger curled on would go through the object and out
    the far side); the nearest approach where it never touches."""
    inside = d <= 0.0
    first = np.argmax(inside, axis=0)  # (T, F) the first index inside (0 when none is)
    before = np.maximum(first - 1, 0)
    at = np.take_along_axis(d, first[None], 0)[0]
    prev = np.take_along_axis(d, before[None], 0)[0]
    touch = np.where(np.abs(prev) < np.abs(at), before, first)
    return np.where(inside.any(axis=0), touch, np.argmin(np.abs(d), axis=0))


def _ramped(value: np.ndarray, where: np.ndarray, radius: int) -> np.ndarray:
    """(T, F) ``value`` where ``where`` holds, smoothed over ``radius`` frames either side and ramped
    in and out over ``radius`` frames beyond the intervals of ``where`` (0 far from them): inside an
    interval, the running mean of ``value`` over its own frames; at its ends, that mean times a ramp
    (a running mean of the interval widened by ``radius``)."""
    x = np.where(where, value, 0.0)
    if radius <= 0 or len(x) == 0:
        return x
    from scipy.ndimage import maximum_filter1d, uniform_filter1d

    size = 2 * radius + 1
    inside = where.astype(np.float64)
    mean = uniform_filter1d(x, size, axis=0, mode="nearest") / np.maximum(
        uniform_filter1d(inside, size, axis=0, mode="nearest"), 1e-12
    )
    ramp = uniform_filter1d(maximum_filter1d(inside, size, axis=0, mode="nearest"), size, axis=0, mode="nearest")
    return np.where(ramp > 0, ramp * mean, 0.0)


@dataclass(frozen=True)
class ContactKept:
    """What :func:`keep_contact` did: the fraction (T, 5) of each finger's way to closed, and the
    fingers' mean distance to the surface over the frames it acted on, in the refined hand it was
    given and after (mm)."""

    fraction: np.ndarray
    distance_before_mm: float | None
    distance_after_mm: float | None

    def summary(self) -> dict[str, float | int | None]:
        acted = self.fraction > 0
        return {
            "contact_kept_finger_frames": int(acted.sum()),
            "contact_kept_mean_fraction": float(self.fraction[acted].mean()) if acted.any() else 0.0,
            "contact_kept_distance_before_mm": self.distance_before_mm,
            "contact_kept_distance_after_mm": self.distance_after_mm,
        }


def keep_contact(
    hand: HandTrajectory,
    parsed: HandTrajectory,
    obj: ObjectTrajectory,
    parsed_obj: ObjectTrajectory,
    sdf,
    hand_model,
    contact_m: float = 0.005,
    release_m: float = 0.005,
    steps: int = 21,
    window: int = 3,
) -> tuple[HandTrajectory, ContactKept]:
    """``hand`` (refined, on ``obj``) with the fingers the parse had touching and it lifted curled
    back onto the surface (module docstring). The evidence is the parse's own hand on its own
    object (``parsed`` on ``parsed_obj``) at the frames where both are valid; the wrist is
    untouched."""
    if not (hand.frames == parsed.frames == obj.frames == parsed_obj.frames):
        raise ValueError("keep_contact: the hand, the parse and the objects differ in frame count")
    T, F = hand.frames, len(FINGER_ORDER)
    seen = np.asarray(parsed.valid, bool) & np.asarray(parsed_obj.valid, bool)
    d_parsed = distal_distances(skin_points(parsed, hand_model), parsed_obj, sdf, hand_model)
    d_net = distal_distances(skin_points(hand, hand_model), obj, sdf, hand_model)
    lost = seen[:, None] & (d_parsed <= contact_m) & (d_net > np.maximum(d_parsed, 0.0) + release_m)
    fraction = np.zeros((T, F))
    if not lost.any():
        return hand, ContactKept(fraction, None, None)
    # each finger's distal distance at each fraction of its way to closed (the fingers' kinematics
    # are independent, so one pose per fraction serves all five)
    grid = np.linspace(0.0, 1.0, max(int(steps), 2))
    closing = _closing(hand.pose)
    d = np.stack([distal_distances(skin_points(hand, hand_model, hand.pose + s * closing), obj, sdf, hand_model)
                  for s in grid])  # fmt: skip
    best = grid[_first_touch(d)]
    fraction = _ramped(best, lost, int(window)) * seen[:, None]  # only where the parse saw
    pose = hand.pose.copy()
    for f in range(F):
        cols = _finger_columns(f)
        pose[:, cols] += fraction[:, f : f + 1] * closing[:, cols]
    kept = replace(hand, pose=pose).with_keypoints()
    d_kept = distal_distances(skin_points(kept, hand_model), obj, sdf, hand_model)
    before = float(np.abs(d_net[lost]).mean() * 1e3)
    after = float(np.abs(d_kept[lost]).mean() * 1e3)
    return kept, ContactKept(fraction, before, after)


def _distances(points: torch.Tensor, R: torch.Tensor, t: torch.Tensor, sdf, margin: float):
    """Signed distance (T, V) of world ``points`` (T, V, 3) to the object at (R, t), and the outward
    unit normal (T, V, 3, world) at the points closer than ``margin`` to the inside (zero elsewhere:
    only those are pushed, and only their gradients are taken)."""
    local = ((points - t[:, None]) @ R).float()  # R^T (p - t), row vectors
    with torch.no_grad():
        d = sdf(local)
    near = d < margin
    n = torch.zeros(points.shape, dtype=torch.float64)
    if bool(near.any()):
        q = local[near].requires_grad_(True)
        (g,) = torch.autograd.grad(sdf(q).sum(), q)
        frames = near.nonzero()[:, 0]
        g = (R[frames] @ g.double()[:, :, None])[:, :, 0]
        n[near] = g / g.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    return d.double(), n


def _regulariser(frames: int, smoothness: float, damping: float) -> np.ndarray:
    """(3T, 3T) the quadratic form of ``smoothness · |second differences|² + damping · |Δ|²`` over the
    translations, coordinates interleaved per frame (index 3t + axis)."""
    D = np.zeros((max(frames - 2, 0), frames))
    for i in range(frames - 2):
        D[i, i : i + 3] = (1.0, -2.0, 1.0)
    return np.kron(smoothness * (D.T @ D) + damping * np.eye(frames), np.eye(3))


#: m, a Gauss-Newton step this small in every frame ends the iterations
_CONVERGED_M = 5e-5

#: the half-bandwidth of that form plus the per-frame 3 × 3 blocks: two frames of three coordinates
_BAND = 6


def _solve(points, R, t, sdf, margin: float, damping: float, smoothness: float, max_shift: float, iterations: int):
    """The translations (T, 3): Gauss-Newton over every frame at once (module docstring); each step's
    normal equations are banded (scipy's ``solveh_banded``)."""
    from scipy.linalg import solveh_banded

    T = len(points)
    L = _regulariser(T, smoothness, damping)
    L_bands = np.zeros((_BAND + 1, 3 * T))
    for k in range(_BAND + 1):
        L_bands[_BAND - k, k:] = np.diagonal(L, k)
    columns = 3 * np.arange(T)
    delta = np.zeros((T, 3))
    for _ in range(iterations):
        d, n = _distances(points + torch.as_tensor(delta)[:, None], R, t, sdf, margin)
        d, n = d.numpy(), n.numpy()
        r = np.maximum(margin - d, 0.0)  # how far each point must move out
        w = (r > 0).astype(np.float64)
        if not w.any():
            break
        w /= np.maximum(w.sum(1, keepdims=True), 1.0)  # each frame's mean over its points inside
        wn = w[..., None] * n
        A = wn.transpose(0, 2, 1) @ n  # (T, 3, 3) the frames' blocks
        bands = L_bands.copy()
        for i in range(3):
            for j in range(i, 3):
                bands[_BAND - (j - i), columns + j] += A[:, i, j]
        g = (wn * r[..., None]).sum(1).reshape(-1) - L @ delta.reshape(-1)
        step = solveh_banded(bands, g).reshape(T, 3)
        delta = delta + step
        norm = np.linalg.norm(delta, axis=1, keepdims=True)
        delta *= max_shift / np.maximum(norm, max_shift)
        if np.abs(step).max() < _CONVERGED_M:
            break
    return delta


def deepest(points: torch.Tensor, obj: ObjectTrajectory, sdf) -> np.ndarray:
    """(T,) m, each frame's deepest skin point inside the object (0 when none is)."""
    return np.maximum(-_object_distances(points, obj, sdf).min(1), 0.0)


def depenetrate(
    hand: HandTrajectory,
    obj: ObjectTrajectory,
    sdf,
    hand_model,
    margin_m: float = 0.0005,
    iterations: int = 8,
    smoothness: float = 1.0,
    damping: float = 0.1,
    max_shift_m: float = 0.01,
) -> tuple[HandTrajectory, Depenetration]:
    """``hand`` translated, frame by frame, out of ``obj`` (both in one frame of reference): its
    skin points (``hand_model``'s) at least ``margin_m`` outside the surface where a translation can
    put them (module docstring). ``sdf``: the object's signed distance (object frame, torch)."""
    if hand.frames != obj.frames:
        raise ValueError(f"the hand has {hand.frames} frames and the object {obj.frames}")
    points = skin_points(hand, hand_model)
    R = torch.as_tensor(obj.T_object[:, :3, :3], dtype=torch.float64)
    t = torch.as_tensor(obj.T_object[:, :3, 3], dtype=torch.float64)
    before = deepest(points, obj, sdf)
    shift = _solve(points, R, t, sdf, margin_m, damping, smoothness, max_shift_m, iterations)
    after = deepest(points + torch.as_tensor(shift)[:, None], obj, sdf)
    moved = HandTrajectory(
        hand.global_orient,
        hand.transl + shift,
        hand.pose,
        hand.keypoints + shift[:, None],
        hand.fps,
        hand.frame,
        hand.valid,
        hand.confidence,
        hand.scale,
    )
    return moved, Depenetration(shift, float(before.mean() * 1e3), float(after.mean() * 1e3))


def physics_step(
    hand: HandTrajectory,
    obj: ObjectTrajectory,
    sdf,
    hand_model,
    cfg,
    parsed: tuple[HandTrajectory, ObjectTrajectory] | None = None,
) -> tuple[HandTrajectory, dict]:
    """The step as ``piom.physics`` (:class:`PIOMPhysicsConfig`) sets it: ``(hand, summary)``. The
    translation out of the object when ``cfg.depenetrate`` is on; then the parse's contacts kept when
    ``cfg.keep_contact`` is on and ``parsed`` (its hand and object) is given. Both
    off: the hand unchanged and an empty summary."""
    summary: dict = {}
    if cfg.depenetrate:
        hand, info = depenetrate(
            hand, obj, sdf, hand_model, cfg.margin_m, cfg.iterations, cfg.smoothness, cfg.damping, cfg.max_shift_m
        )
        summary.update(info.summary())
    if cfg.keep_contact and parsed is not None:
        hand, kept = keep_contact(
            hand, parsed[0], obj, parsed[1], sdf, hand_model,
            cfg.contact_m, cfg.release_m, cfg.contact_steps, cfg.contact_window,
        )  # fmt: skip
        summary.update(kept.summary())
    return hand, summary
