"""PIOM's physics step: the refined hand made to touch the object it holds without crossing it.

The network is trained with the paper's penetration loss, but its residuals are small corrections
of a parsed trajectory and a skin point a few millimetres inside the object costs the loss little
(it is a mean over every skin point and frame). What a physics simulator and a retargeted robot
hand need is a hand that touches the surface and does not cross it. This step does that after the
network, in three parts (each its own switch in ``piom.physics``); the wrist's rotation stays the
network's throughout:

1. **Fingers out** (:func:`open_fingers`): a finger whose skin lies more than ``margin_m`` inside
   the object opens (its joints' flexion a fraction of the way to their lower anatomical limits)
   until it is out. A power grip through a handle is fingers closed too far; one translation of
   the whole hand cannot free fingers on opposite faces and pushes the wrist off the handle
   instead (on the drill, 5 -> 12 mm from the truth's wrist at the grasp).
2. **Translation out** (:func:`depenetrate`): what is still inside (the palm, a finger at its
   limit) is pushed out by one translation per frame. Each skin point's signed distance ``d`` and
   outward normal ``n`` come from the object's signed-distance grid under the frame's object pose
   (the grid's gradient, by autograd); the translations ``Δ_t`` of all frames minimise, by
   Gauss-Newton steps (``iterations``), ``Σ_t mean_{v inside} (n_v·Δ_t − (margin − d_v))² +
   smoothness Σ_t |Δ_{t-1} − 2Δ_t + Δ_{t+1}|² + damping Σ_t |Δ_t|²`` (the second differences keep
   the correction free of jerk; the damping leaves a frame whose skin is outside where it is). Each
   step's normal equations are banded (two frames of three coordinates); no frame moves more than
   ``max_shift_m``.
3. **Contacts kept** (:func:`keep_contact`): where a finger's distal segment touches the object in
   the parsed trajectory (within ``contact_m``) and the refined finger is more than ``release_m``
   farther off, that finger curls (flexion toward the upper limits) until its distal segment first
   touches the surface. A grasp holds with the fingers that touch; a finger the network lifts off a
   handle the depth showed it on is a grasp lost. Curling, not the parse's own angles: the parse's
   wrist is not the refined one, and on the drill its angles put the lifted fingers back only to
   4-10 mm off the handle.

Parts 1 and 3 search each finger's fraction on a grid (``finger_steps``) and refine the first
crossing of the surface by bisection (``finger_bisections``; a finger curled on would go through
the object and out the far side); the fractions are averaged and ramped over ``finger_window``
frames either side, so no finger jumps. What is left inside is reported (``depth_after_mm``)
rather than hidden.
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
    return _posed(hand.global_orient, hand.transl, hand.pose if pose is None else pose, hand.scale, hand_model)


def _posed(global_orient, transl, pose, scale: float, hand_model) -> torch.Tensor:
    """(N, V, 3) float64 skin points of N frames' wrist rotations (N, 3), positions and poses."""
    from gen2real.hand import HandShape

    dt = hand_model.dtype
    n = len(transl)
    shape = HandShape(torch.full((n,), scale, dtype=dt), torch.ones((n, 5), dtype=dt))
    with torch.no_grad():
        orient, pose, transl = (torch.as_tensor(a, dtype=dt) for a in (global_orient, pose, transl))
        out = hand_model(orient, pose, transl, shape=shape)
    return out.points.double()


def object_distances(points: torch.Tensor, obj: ObjectTrajectory, sdf) -> np.ndarray:
    """(T, V) signed distance (m, < 0 inside) of world ``points`` (T, V, 3) to ``obj`` per frame."""
    return _pose_distances(points, obj.T_object, sdf)


def _pose_distances(points: torch.Tensor, T_object: np.ndarray, sdf) -> np.ndarray:
    """(N, V) signed distance of world ``points`` (N, V, 3) to the object at the poses (N, 4, 4)."""
    R = torch.as_tensor(T_object[:, :3, :3])
    t = torch.as_tensor(T_object[:, :3, 3])
    local = ((points - t[:, None]) @ R).float()
    with torch.no_grad():
        return sdf(local).double().numpy()


def finger_distances(points: torch.Tensor, obj: ObjectTrajectory, sdf, hand_model, distal: bool = True) -> np.ndarray:
    """(T, 5) m, per finger (thumb..little), the signed distance of the nearest skin point of its
    distal segment (``distal``) or of all three segments to the object (< 0: inside)."""
    return _per_finger(object_distances(points, obj, sdf), hand_model, distal)


def _per_finger(d: np.ndarray, hand_model, distal: bool) -> np.ndarray:
    """(N, 5) the nearest of the skin points' distances ``d`` (N, V) on each finger's distal segment
    (``distal``) or on its three segments."""
    cap = hand_model.point_capsule.numpy()
    parts = [(cap == 3 * f + 2) if distal else (cap // 3 == f) & (cap < 15) for f in range(len(FINGER_ORDER))]
    return np.stack([d[:, part].min(1) for part in parts], 1)


def distal_distances(points: torch.Tensor, obj: ObjectTrajectory, sdf, hand_model) -> np.ndarray:
    """(T, 5) m, per finger, the signed distance of its distal segment's nearest skin point."""
    return finger_distances(points, obj, sdf, hand_model, distal=True)


def _finger_columns(finger: int) -> list[int]:
    """The columns of the 45-D pose that hold ``finger``'s (FINGER_ORDER index) three joints."""
    return [3 * (j - 1) + k for j in FINGERS[FINGER_ORDER[finger]][0] for k in range(3)]


def _flexion_step(pose: np.ndarray, closing: bool) -> np.ndarray:
    """(T, 45) the change of ``pose`` that takes every joint's flexion to its anatomical upper
    (``closing``) or lower limit (:class:`~gen2real.hand.limits.JointLimits`; twist and abduction
    unchanged, a joint already past that limit unchanged): ``pose + s · step`` curls the fingers
    (or opens them) a fraction ``s`` of their way."""
    from gen2real.hand.limits import JointLimits

    limits = JointLimits(dtype=torch.float64)
    local = limits.to_local(torch.as_tensor(pose, dtype=torch.float64))
    step = torch.zeros_like(local)
    if closing:
        step[..., 1] = (limits.hi[:, 1] - local[..., 1]).clamp_min(0.0)
    else:
        step[..., 1] = (limits.lo[:, 1] - local[..., 1]).clamp_max(0.0)
    return limits.from_local(step).numpy()


def _moved(pose: np.ndarray, step: np.ndarray, fraction: np.ndarray) -> np.ndarray:
    """(T, 45) ``pose`` with each finger moved ``fraction`` (T, 5) of ``step`` (its own columns)."""
    out = pose.copy()
    for f in range(fraction.shape[1]):
        cols = _finger_columns(f)
        out[:, cols] += fraction[:, f : f + 1] * step[:, cols]
    return out


def _crossing(
    distance, pose: np.ndarray, step: np.ndarray, steps: int, bisections: int, inward: bool, start: np.ndarray
) -> np.ndarray:
    """(T, 5) the fraction of ``step`` at which each finger first crosses the surface: going in
    (``inward``: the first fraction whose ``distance`` is ≤ 0) or coming out (≥ 0). A grid of
    ``steps`` fractions from 0 to 1, then ``bisections`` halvings of the interval before the first
    crossing. A finger that never crosses: its nearest approach (``inward``) or its farthest point
    out. ``distance(poses)`` gives the fingers' signed distances (K, T, 5) of K poses (K, T, 45)
    in one pass; the fingers' kinematics are independent, so one pose serves all five (each at its
    own fraction). ``start`` (T, 5): the distances at fraction 0 (``pose`` itself), known to the
    caller, so the grid's first pose is not posed again."""
    grid = np.linspace(0.0, 1.0, max(int(steps), 2))
    d = np.concatenate([start[None], distance(pose[None] + grid[1:, None, None] * step[None])])  # (K, T, F)
    crossed = d <= 0.0 if inward else d >= 0.0
    ever = crossed.any(axis=0)
    k = np.argmax(crossed, axis=0)
    hi = grid[k]
    lo = grid[np.maximum(k - 1, 0)]
    for _ in range(int(bisections)):
        mid = 0.5 * (lo + hi)
        inside = distance(_moved(pose, step, mid)[None])[0] <= 0.0
        done = inside if inward else ~inside
        hi, lo = np.where(done, mid, hi), np.where(done, lo, mid)
    never = grid[np.argmin(np.abs(d), axis=0) if inward else np.argmax(d, axis=0)]
    return np.where(ever, hi, never)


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
class FingerMove:
    """What :func:`open_fingers` or :func:`keep_contact` did: the fraction (T, 5) of each finger's
    way (to open or to closed), and the fingers' mean distance to the surface over the frames it
    acted on, in the hand it was given and after (mm; None when it acted on none)."""

    fraction: np.ndarray
    distance_before_mm: float | None
    distance_after_mm: float | None

    def summary(self, prefix: str) -> dict[str, float | int | None]:
        acted = self.fraction > 0
        return {
            f"{prefix}_finger_frames": int(acted.sum()),
            f"{prefix}_mean_fraction": float(self.fraction[acted].mean()) if acted.any() else 0.0,
            f"{prefix}_distance_before_mm": self.distance_before_mm,
            f"{prefix}_distance_after_mm": self.distance_after_mm,
        }


def _move_fingers(
    hand, obj, sdf, hand_model, current, where, closing: bool, distal: bool, steps, bisections, window, gate=None
):
    """``hand`` with the fingers flagged in ``where`` (T, 5) moved along their flexion (closing or
    opening) to where they first cross the surface (:func:`_crossing`), the fractions smoothed and
    ramped (:func:`_ramped`) and zeroed where ``gate`` (T,) is false. ``current`` (T, 5): the
    fingers' distances now (:func:`finger_distances` with ``distal``), which flagged them."""
    T, F = hand.frames, len(FINGER_ORDER)
    if not where.any():
        return hand, FingerMove(np.zeros((T, F)), None, None)
    step = _flexion_step(hand.pose, closing)
    rows = np.flatnonzero(where.any(axis=1))  # only the frames with a finger to move are searched
    n = len(rows)
    orient, transl, poses_T = hand.global_orient[rows], hand.transl[rows], obj.T_object[rows]

    def distance(poses):  # (K, n, 45) -> (K, n, F), the K poses posed as one batch of K·n frames
        k = len(poses)
        points = _posed(np.tile(orient, (k, 1)), np.tile(transl, (k, 1)), poses.reshape(k * n, -1), hand.scale,
                        hand_model)  # fmt: skip
        d = _pose_distances(points, np.tile(poses_T, (k, 1, 1)), sdf)
        return _per_finger(d, hand_model, distal).reshape(k, n, -1)

    crossing = np.zeros((T, F))
    crossing[rows] = _crossing(
        distance, hand.pose[rows], step[rows], steps, bisections, inward=closing, start=current[rows]
    )
    fraction = _ramped(crossing, where, int(window))
    if gate is not None:
        fraction = fraction * gate[:, None]
    moved = replace(hand, pose=_moved(hand.pose, step, fraction)).with_keypoints()
    after = distance(moved.pose[rows][None])[0]
    return moved, FingerMove(
        fraction, float(np.abs(current[where]).mean() * 1e3), float(np.abs(after[where[rows]]).mean() * 1e3)
    )


def open_fingers(
    hand: HandTrajectory,
    obj: ObjectTrajectory,
    sdf,
    hand_model,
    margin_m: float = 0.0005,
    steps: int = 11,
    bisections: int = 5,
    window: int = 3,
) -> tuple[HandTrajectory, FingerMove]:
    """``hand`` with each finger that lies more than ``margin_m`` inside ``obj`` opened (its joints'
    flexion toward the lower limit) until it is out (module docstring); the wrist untouched."""
    now = finger_distances(skin_points(hand, hand_model), obj, sdf, hand_model, distal=False)
    return _move_fingers(hand, obj, sdf, hand_model, now, now < -margin_m, False, False, steps, bisections, window)


def keep_contact(
    hand: HandTrajectory,
    parsed: HandTrajectory,
    obj: ObjectTrajectory,
    parsed_obj: ObjectTrajectory,
    sdf,
    hand_model,
    contact_m: float = 0.005,
    release_m: float = 0.005,
    steps: int = 11,
    bisections: int = 5,
    window: int = 3,
) -> tuple[HandTrajectory, FingerMove]:
    """``hand`` (refined, on ``obj``) with the fingers the parse had touching and it lifted curled
    back onto the surface (module docstring). The evidence is the parse's own hand on its own
    object (``parsed`` on ``parsed_obj``) at the frames where both are valid; the wrist is
    untouched."""
    if not (hand.frames == parsed.frames == obj.frames == parsed_obj.frames):
        raise ValueError("keep_contact: the hand, the parse and the objects differ in frame count")
    seen = np.asarray(parsed.valid, bool) & np.asarray(parsed_obj.valid, bool)
    d_parsed = distal_distances(skin_points(parsed, hand_model), parsed_obj, sdf, hand_model)
    d_now = distal_distances(skin_points(hand, hand_model), obj, sdf, hand_model)
    lost = seen[:, None] & (d_parsed <= contact_m) & (d_now > np.maximum(d_parsed, 0.0) + release_m)
    return _move_fingers(hand, obj, sdf, hand_model, d_now, lost, True, True, steps, bisections, window, gate=seen)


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
    """(T, T) the quadratic form of ``smoothness · |second differences|² + damping · |Δ|²`` over one
    coordinate of the translations (the same for each of the three)."""
    D = np.zeros((max(frames - 2, 0), frames))
    for i in range(frames - 2):
        D[i, i : i + 3] = (1.0, -2.0, 1.0)
    return smoothness * (D.T @ D) + damping * np.eye(frames)


#: m, a Gauss-Newton step this small in every frame ends the iterations
_CONVERGED_M = 5e-5

#: the half-bandwidth of that form plus the per-frame 3 × 3 blocks: two frames of three coordinates
_BAND = 6


def _solve(points, R, t, sdf, margin: float, damping: float, smoothness: float, max_shift: float, iterations: int):
    """The translations (T, 3): Gauss-Newton over every frame at once (module docstring); each step's
    normal equations are banded (scipy's ``solveh_banded``)."""
    from scipy.linalg import solveh_banded

    T = len(points)
    M = _regulariser(T, smoothness, damping)  # per coordinate; the full form is M ⊗ I₃ (index 3t + axis)
    L = np.zeros((3 * T, 3 * T))
    for axis in range(3):
        L[axis::3, axis::3] = M
    L_bands = np.zeros((_BAND + 1, 3 * T))
    for m in range(3):  # frame offset m is coordinate offset 3m; the other offsets are zero
        L_bands[_BAND - 3 * m, 3 * m :] = np.repeat(np.diagonal(M, m), 3)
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
        g = (wn * r[..., None]).sum(1).reshape(-1) - L @ delta.reshape(-1)  # the dense product: as before, to the bit
        step = solveh_banded(bands, g).reshape(T, 3)
        delta = delta + step
        norm = np.linalg.norm(delta, axis=1, keepdims=True)
        delta *= max_shift / np.maximum(norm, max_shift)
        if np.abs(step).max() < _CONVERGED_M:
            break
    return delta


def deepest(points: torch.Tensor, obj: ObjectTrajectory, sdf) -> np.ndarray:
    """(T,) m, each frame's deepest skin point inside the object (0 when none is)."""
    return np.maximum(-object_distances(points, obj, sdf).min(1), 0.0)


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
    """The step as ``piom.physics`` (:class:`PIOMPhysicsConfig`) sets it: ``(hand, summary)``. In
    order: the fingers inside the object opened out of it (``cfg.open_fingers``), the translation
    out of the object (``cfg.depenetrate``), the parse's contacts kept (``cfg.keep_contact``, when
    ``parsed``, its hand and object, is given). All off: the hand unchanged, an empty summary."""
    summary: dict = {}
    if cfg.open_fingers:
        hand, opened = open_fingers(
            hand, obj, sdf, hand_model, cfg.margin_m, cfg.finger_steps, cfg.finger_bisections, cfg.finger_window
        )
        summary.update(opened.summary("fingers_opened"))
    if cfg.depenetrate:
        hand, info = depenetrate(
            hand, obj, sdf, hand_model, cfg.margin_m, cfg.iterations, cfg.smoothness, cfg.damping, cfg.max_shift_m
        )
        summary.update(info.summary())
    if cfg.keep_contact and parsed is not None:
        hand, kept = keep_contact(
            hand, parsed[0], obj, parsed[1], sdf, hand_model,
            cfg.contact_m, cfg.release_m, cfg.finger_steps, cfg.finger_bisections, cfg.finger_window,
        )  # fmt: skip
        summary.update(kept.summary("contact_kept"))
    return hand, summary
