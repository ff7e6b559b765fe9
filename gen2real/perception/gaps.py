"""The object's poses in the frames the parse could not see it, from the hand that moves it.

The object tracker leaves a frame invalid when the object is hidden (by the hand, mostly), too
few of its points are seen, or the registration jumps (:mod:`gen2real.perception.object_track`);
its pose is then the last one seen. That is right while nothing touches the object, and wrong once
the hand has closed on it and lifts it out of view: the reference would have the object stay on
the table while the hand rises. :func:`fill_object_gaps` (world frame, after alignment) walks each
run of unseen frames from the last seen pose:

* **held** while the hand does not lift it: the pose stays;
* **carried** once the gripping hand lifts: the object moves rigidly with the wrist from the
  frame the wrist was lowest (the grasp) after it first gripped, if the wrist then rose
  ``lift_m``. The hand grips when its thumb tip and another fingertip are within ``grip_m`` of the
  posed object's surface at points whose normals oppose (the two press from opposite sides;
  fingertips hovering over one face do not). A hand closing on an object that stands on the table
  does not move it much; the lift does;
* a run that ends in a seen frame has its rule's end pose brought onto that frame's pose
  gradually (the position by a linear share of the gap, the rotation by slerp), so the trajectory
  does not jump.

Frames before the object is first seen keep its first seen pose (it stands still until touched).
The filled frames stay flagged not seen (``valid`` false); the labels say what filled each.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation, Slerp

from gen2real.trajectory import HandTrajectory, ObjectTrajectory

#: MANO tip keypoints, thumb first (:class:`~gen2real.trajectory.HandTrajectory`'s order)
_THUMB_TIP, _OTHER_TIPS = 16, (17, 18, 19, 20)
SEEN, HELD, CARRIED = "seen", "held", "carried"


def wrist_frames(hand: HandTrajectory) -> np.ndarray:
    """(T, 4, 4) the hand's rigid frame: the wrist keypoint, rotated by the global orientation
    (MANO rotates the hand about its root joint, not about ``transl``)."""
    W = np.repeat(np.eye(4)[None], hand.frames, axis=0)
    W[:, :3, :3] = Rotation.from_rotvec(hand.global_orient).as_matrix()
    W[:, :3, 3] = hand.keypoints[:, 0]
    return W


def grips(tips: np.ndarray, T_object: np.ndarray, model_tree: cKDTree, normals: np.ndarray, grip_m: float) -> bool:
    """Whether the fingertips ``tips`` (5, 3: thumb first, world) hold the object posed at
    ``T_object``: the thumb tip and another within ``grip_m`` of its surface samples, at samples
    whose ``normals`` (object frame) point apart (a negative dot product)."""
    local = (tips - T_object[:3, 3]) @ T_object[:3, :3]
    d, j = model_tree.query(local, distance_upper_bound=grip_m)
    near = np.isfinite(d)
    if not near[0]:
        return False
    others = np.flatnonzero(near[1:]) + 1
    return bool(len(others) and (normals[j[others]] @ normals[j[0]] < 0.0).any())


def _lift_anchor(z: np.ndarray, grip: list[bool], lift_m: float) -> int | None:
    """Index (into ``z``, the wrist's heights) of the carry's start: after the first gripping
    frame, the frame the wrist was lowest before it rose ``lift_m``; None if it never does.
    The heights are median-filtered over 5 frames first (a parsed wrist jitters by millimetres)."""
    if not any(grip):
        return None
    z = ndimage.median_filter(np.asarray(z, dtype=np.float64), size=5, mode="nearest")
    low = grip.index(True)
    for k in range(low, len(z)):
        if z[k] < z[low]:
            low = k
        elif z[k] - z[low] > lift_m:
            return low
    return None


def fill_object_gaps(
    hand: HandTrajectory,
    obj: ObjectTrajectory,
    model_points: np.ndarray,
    model_normals: np.ndarray,
    grip_m: float,
    lift_m: float = 0.02,
) -> tuple[ObjectTrajectory, list[str]]:
    """``obj`` with its unseen frames filled (see the module docstring), and each frame's label
    (``seen``, ``held``, ``carried``). ``hand`` and ``obj`` share a frame and their frames;
    ``model_points`` (N, 3) are the object's surface samples and ``model_normals`` (N, 3) their
    outward normals, object frame; the frame's z axis points up (the Scene's world: the table's
    normal)."""
    n = obj.frames
    if hand.frames != n or hand.frame != obj.frame:
        raise ValueError(f"fill_object_gaps needs a hand and an object of one frame and {n} frames")
    seen = np.asarray(obj.valid, bool)
    labels = [SEEN if s else HELD for s in seen]
    if not seen.any():
        return obj, labels
    tree = cKDTree(np.asarray(model_points, dtype=np.float64))
    normals = np.asarray(model_normals, dtype=np.float64)
    W = wrist_frames(hand)
    tips = hand.keypoints[:, [_THUMB_TIP, *_OTHER_TIPS]]
    T = obj.T_object.copy()
    first = int(np.argmax(seen))
    T[:first] = T[first]
    i = first + 1
    while i < n:
        if seen[i]:
            i += 1
            continue
        a = i  # a run of unseen frames [a, b)
        b = a
        while b < n and not seen[b]:
            b += 1
        held = T[a - 1]
        stop = min(b + 1, n)  # one step past the run: where the rule would have the object at b
        grip = [bool(hand.valid[k]) and grips(tips[k], held, tree, normals, grip_m) for k in range(a, stop)]
        anchor = _lift_anchor(W[a:stop, 2, 3], grip, lift_m)
        pred = [held if anchor is None or j < anchor else W[a + j] @ np.linalg.inv(W[a + anchor]) @ held
                for j in range(stop - a)]  # fmt: skip
        for j, k in enumerate(range(a, b)):
            T[k] = pred[j]
            labels[k] = HELD if anchor is None or j < anchor else CARRIED
        if b < n:  # bring the rule's pose at b onto the pose seen there, over the run
            end = pred[-1]
            dt = T[b, :3, 3] - end[:3, 3]
            dR = Rotation.from_matrix(T[b, :3, :3] @ end[:3, :3].T)
            slerp = Slerp([0.0, 1.0], Rotation.concatenate([Rotation.identity(), dR]))
            for k in range(a, b):
                f = (k - a + 1) / (b - a + 1)
                T[k, :3, 3] += f * dt
                T[k, :3, :3] = slerp(f).as_matrix() @ T[k, :3, :3]
        i = b
    return replace(obj, T_object=T), labels
