"""One human hand trajectory type and one object trajectory type, for every stage that moves a
hand or an object through time: the demonstrator and its GroundTruth, parse, align, retarget
(and next PIOM). The records in ``artifacts_schema/`` are these types plus their provenance.

Both are frozen and sampled at a fixed rate from t = 0: frame ``i`` is at ``times[i] = i / fps``
seconds. Everything is expressed in one ``frame``: ``"camera"`` (each video frame's own camera,
optical axes: x right, y down, z forward) or ``"world"`` (the Scene's world frame, z up). Units
are metres and radians. A frame whose ``valid`` is false holds the last valid estimate (or the
first valid one, before it) and readers must mask it; values are always finite: a missing
estimate is an invalid frame, never NaN.

:func:`keypoints_from` is the one place that turns a hand's motion (wrist, pose, scale) into its
21 keypoints.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from gen2real.errors import Gen2RealError

#: the frames a trajectory can be expressed in
FRAMES = ("camera", "world")


class TrajectoryError(Gen2RealError, ValueError):
    """A trajectory's arrays have the wrong shape, hold NaN / Inf, or disagree with each other."""


@functools.cache
def _default_hand():
    import torch

    from gen2real.hand import HandModel

    return HandModel(n_points=64, dtype=torch.float64)  # keypoints do not depend on the skin points


def keypoints_from(global_orient: np.ndarray, transl: np.ndarray, pose: np.ndarray, scale: float = 1.0,
                   model=None) -> np.ndarray:  # fmt: skip
    """The 21 MANO-order keypoints of a hand's motion, by forward kinematics of the hand model.

    Args:
        global_orient: (T, 3) wrist axis-angle, rad, in any frame.
        transl: (T, 3) wrist position, m, same frame.
        pose: (T, 45) MANO axis-angles of joints 1..15 relative to their parents, rad.
        scale: the hand's global size factor (:class:`~gen2real.hand.HandShape` ``scale``; the
            fingers' own scales are 1).
        model: the hand model; default the project's :class:`~gen2real.hand.HandModel` in
            float64. At ``scale`` 1 no shape is passed, so any model with its call signature
            works (the licensed MANO hand, :class:`~gen2real.hand.mano.ManoHand`, too).

    Returns:
        (T, 21, 3) float64 keypoints, m, in the frame of ``global_orient`` and ``transl``.
    """
    import torch

    from gen2real.hand import HandShape

    model = _default_hand() if model is None else model
    dt = model.dtype

    def to(x):
        return torch.as_tensor(np.asarray(x, dtype=np.float64), dtype=dt)

    shape = None
    if float(scale) != 1.0:
        shape = HandShape(torch.tensor(float(scale), dtype=dt), torch.ones(5, dtype=dt))
    with torch.no_grad():
        out = model(to(global_orient), to(pose), to(transl), shape=shape, with_points=False)
    return out.keypoints.numpy().astype(np.float64)


def _array(owner: str, name: str, value: Any, shape: tuple[int, ...], dtype=np.float64) -> np.ndarray:
    arr = np.asarray(value, dtype=dtype)
    if arr.shape != shape:
        raise TrajectoryError(f"{owner}.{name} must have shape {shape}, got {arr.shape}")
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0].tolist()
        raise TrajectoryError(
            f"the {owner} has non-finite values in {name} (first at index {bad}): mark the frame invalid instead"
        )
    return arr


def _common(owner: str, obj, n: int, score: str) -> None:
    """Checks and defaults of the fields both trajectory types share (``score``: confidence or fitness)."""
    if n == 0:
        raise TrajectoryError(f"a {owner} needs at least one frame")
    if obj.frame not in FRAMES:
        raise TrajectoryError(f"{owner}.frame must be one of {FRAMES}, got {obj.frame!r}")
    fps = float(obj.fps)
    if not np.isfinite(fps) or fps <= 0:
        raise TrajectoryError(f"{owner}.fps must be a positive frame rate (frames per second), got {obj.fps!r}")
    object.__setattr__(obj, "fps", fps)
    valid = np.ones(n, bool) if obj.valid is None else np.asarray(obj.valid)
    if valid.shape != (n,) or valid.dtype.kind not in "bi" or not np.isin(valid, (0, 1)).all():
        raise TrajectoryError(f"{owner}.valid must be ({n},) booleans, got {valid.dtype} {valid.shape}")
    object.__setattr__(obj, "valid", valid.astype(bool))
    value = getattr(obj, score)
    arr = _array(owner, score, obj.valid.astype(np.float64) if value is None else value, (n,))
    if arr.min() < 0.0 or arr.max() > 1.0:
        raise TrajectoryError(f"{owner}.{score} must lie in [0, 1], got [{arr.min():.3g}, {arr.max():.3g}]")
    object.__setattr__(obj, score, arr)


def _per_frame(T: np.ndarray, n: int, name: str) -> np.ndarray:
    """One rigid transform (4, 4) or one per frame (n, 4, 4), as (n, 4, 4)."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape == (4, 4):
        T = np.broadcast_to(T, (n, 4, 4))
    if T.shape != (n, 4, 4) or not np.all(np.isfinite(T)):
        raise TrajectoryError(f"{name} must be a finite (4, 4) or ({n}, 4, 4) transform, got {T.shape}")
    return T


def _check_rigid(owner: str, name: str, T: np.ndarray) -> None:
    R = T[:, :3, :3]
    ortho = np.abs(R @ np.swapaxes(R, 1, 2) - np.eye(3)).max(axis=(1, 2))
    bottom = np.abs(T[:, 3] - [0.0, 0.0, 0.0, 1.0]).max(axis=1)
    bad = np.flatnonzero((ortho > 1e-5) | (bottom > 1e-9) | (np.linalg.det(R) < 0))
    if len(bad):
        raise TrajectoryError(f"{owner}.{name} is not a rigid transform in frame(s) {bad[:5].tolist()}")


@dataclass(frozen=True, eq=False)
class HandTrajectory:
    """A human hand over T frames, in MANO's parameters and keypoints.

    Args:
        global_orient: (T, 3) wrist axis-angle in ``frame``, rad (the wrist frame: x along the
            middle finger, y toward the thumb, z out of the back of the hand).
        transl: (T, 3) wrist joint position in ``frame``, m.
        pose: (T, 45) MANO axis-angles of joints 1..15 relative to their parents, rad.
        keypoints: (T, 21, 3) MANO order (16 joints, then the tips thumb..little) in ``frame``, m.
            Usually :func:`keypoints_from` the motion (:meth:`from_motion`); a parser may hold
            keypoints it observed or refined instead.
        fps: frames per second; frame ``i`` is at ``i / fps`` s.
        frame: ``"camera"`` or ``"world"``.
        valid: (T,) bool, default all true.
        confidence: (T,) in [0, 1], default 1 where valid, 0 elsewhere.
        scale: the hand's global size factor, fixed over the sequence.
    """

    global_orient: np.ndarray
    transl: np.ndarray
    pose: np.ndarray
    keypoints: np.ndarray
    fps: float
    frame: str = "world"
    valid: np.ndarray | None = None
    confidence: np.ndarray | None = None
    scale: float = 1.0

    def __post_init__(self) -> None:
        owner = "hand trajectory"
        n = len(np.atleast_1d(np.asarray(self.transl)))
        for name, shape in (("global_orient", (n, 3)), ("transl", (n, 3)), ("pose", (n, 45)),
                            ("keypoints", (n, 21, 3))):  # fmt: skip
            object.__setattr__(self, name, _array(owner, name, getattr(self, name), shape))
        _common(owner, self, n, "confidence")
        scale = float(self.scale)
        if not np.isfinite(scale) or scale <= 0:
            raise TrajectoryError(f"{owner}.scale must be a positive factor, got {self.scale!r}")
        object.__setattr__(self, "scale", scale)

    @classmethod
    def from_motion(cls, global_orient: np.ndarray, transl: np.ndarray, pose: np.ndarray, *, fps: float,
                    frame: str = "world", valid: np.ndarray | None = None, confidence: np.ndarray | None = None,
                    scale: float = 1.0, model=None) -> HandTrajectory:  # fmt: skip
        """A trajectory whose keypoints are the motion's own (:func:`keypoints_from`)."""
        kp = keypoints_from(global_orient, transl, pose, scale, model)
        return cls(global_orient, transl, pose, kp, fps, frame, valid, confidence, scale)

    @property
    def frames(self) -> int:
        """T, the number of frames."""
        return len(self.transl)

    @property
    def times(self) -> np.ndarray:
        """(T,) s: frame ``i`` at ``i / fps``."""
        return np.arange(self.frames) / self.fps

    def wrist_poses(self) -> np.ndarray:
        """(T, 4, 4) the wrist frame's pose in ``frame`` (``T_frame_wrist``)."""
        T = np.repeat(np.eye(4)[None], self.frames, axis=0)
        T[:, :3, :3] = Rotation.from_rotvec(self.global_orient).as_matrix()
        T[:, :3, 3] = self.transl
        return T

    def with_keypoints(self, model=None) -> HandTrajectory:
        """The same motion with its keypoints recomputed from it (:func:`keypoints_from`)."""
        return replace(self, keypoints=keypoints_from(self.global_orient, self.transl, self.pose, self.scale, model))

    def transformed(self, T_new_old: np.ndarray, frame: str) -> HandTrajectory:
        """The trajectory in another frame: ``T_new_old`` (4, 4), or (T, 4, 4) one per frame (each
        video frame's camera into the world: ``T_world_camera``), maps this ``frame`` to ``frame``.
        The pose (relative joint rotations) is unchanged."""
        T = _per_frame(T_new_old, self.frames, "T_new_old")
        R, t = T[:, :3, :3], T[:, :3, 3]
        orient = (Rotation.from_matrix(R) * Rotation.from_rotvec(self.global_orient)).as_rotvec()
        transl = np.einsum("tij,tj->ti", R, self.transl) + t
        keypoints = np.einsum("tij,tkj->tki", R, self.keypoints) + t[:, None]
        return replace(self, global_orient=orient, transl=transl, keypoints=keypoints, frame=frame)


@dataclass(frozen=True, eq=False)
class ObjectTrajectory:
    """A rigid object over T frames.

    Args:
        T_object: (T, 4, 4) the object's pose in ``frame`` (``T_frame_object``), m.
        fps: frames per second; frame ``i`` is at ``i / fps`` s.
        frame: ``"camera"`` or ``"world"``.
        valid: (T,) bool, default all true.
        fitness: (T,) in [0, 1], the share of the observed object points the posed mesh explains
            (registration fitness); default 1 where valid, 0 elsewhere.
    """

    T_object: np.ndarray
    fps: float
    frame: str = "world"
    valid: np.ndarray | None = None
    fitness: np.ndarray | None = None

    def __post_init__(self) -> None:
        owner = "object trajectory"
        n = len(np.atleast_1d(np.asarray(self.T_object)))
        T = _array(owner, "T_object", self.T_object, (n, 4, 4))
        _check_rigid(owner, "T_object", T)
        object.__setattr__(self, "T_object", T)
        _common(owner, self, n, "fitness")

    @property
    def frames(self) -> int:
        """T, the number of frames."""
        return len(self.T_object)

    @property
    def times(self) -> np.ndarray:
        """(T,) s: frame ``i`` at ``i / fps``."""
        return np.arange(self.frames) / self.fps

    @property
    def positions(self) -> np.ndarray:
        """(T, 3) the object frame's origin in ``frame``, m."""
        return self.T_object[:, :3, 3]

    def transformed(self, T_new_old: np.ndarray, frame: str) -> ObjectTrajectory:
        """The trajectory in another frame: ``T_new_old`` (4, 4) or (T, 4, 4) maps this ``frame`` to ``frame``."""
        return replace(self, T_object=_per_frame(T_new_old, self.frames, "T_new_old") @ self.T_object, frame=frame)
