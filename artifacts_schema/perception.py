"""HandTrajectory, ObjectTrajectory (stage 3, parse) and InteractionTrajectory (stage 4, align)
records, and their MCAP layout.

Every file starts with ``/<ns>/info`` (gen2real.PerceptionInfo, t=0) and the exact arrays on
``/<ns>/arrays`` (gen2real.NDArray, one message per array, t=0); per-frame views follow at
t = frame / fps:

* HandTrajectory (``hand_trajectory.mcap``, ns ``hand``): ``/hand/state`` (gen2real.HandState:
  wrist, 45-D pose, 21 MANO-order keypoints, ``valid``, ``confidence``), ``/hand/skeleton``
  (foxglove.SceneUpdate lines), ``/tf`` (frame → ``wrist``).
* ObjectTrajectory (``object_trajectory.mcap``, ns ``object``): ``/object/pose``
  (foxglove.PoseInFrame), ``/tf`` (frame → ``object``).
* InteractionTrajectory (``interaction.mcap``, ns ``interaction``): everything of both in the
  world frame, plus ``/tf`` world → ``camera`` (the estimated camera of each frame), and the
  observed clouds, world frame, on ``/hand/points`` and ``/object/points`` (foxglove.PointCloud).
  A refined trajectory (stage 5, PIOM) also carries *overlays*, other hand-object trajectories of
  the same frames drawn beside it (``parsed``, ``ground_truth``): ``/<name>/hand/state``,
  ``/<name>/hand/skeleton``, ``/<name>/object/pose`` and ``/tf`` world → ``<name>/wrist``,
  ``<name>/object``; their exact arrays are ``overlay.<name>.*`` on ``/interaction/arrays``.

``frame`` is ``camera`` (each frame's own camera, optical axes) or ``world``. A frame whose
``valid`` is false holds the last valid estimate (or the first valid one before it); readers
must mask with ``valid``. Non-finite values are refused: a NaN pose is an error, not data.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from artifacts_schema import foxglove as fx
from artifacts_schema.errors import NonFiniteValueError, SchemaError
from artifacts_schema.mcap_io import McapReader, McapWriter, decode_ndarray, encode_ndarray
from artifacts_schema.scene import CAMERA, OBJECT, WORLD, _read_version, _write_provenance
from artifacts_schema.video import HAND_EDGES, hand_state
from gen2real.trajectory import FRAMES, HandTrajectory, ObjectTrajectory, TrajectoryError

PERCEPTION_SCHEMA_VERSION = 1
__all__ = ["FRAMES", "HandTrajectoryRecord", "InteractionTrajectoryRecord", "ObjectTrajectoryRecord"]


def _ns(i: int, fps: float) -> int:
    return round(i * 1e9 / fps)


def _finite(name: str, arr: np.ndarray) -> None:
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0].tolist()
        raise NonFiniteValueError(f"{name} holds a non-finite value at {bad}: mark the frame invalid instead")


def _info(w: McapWriter, ns: str, kind: str, rec, frames: int, extra: dict[str, Any]) -> None:
    w.add_json(f"/{ns}/info", "gen2real.PerceptionInfo", {
        "schema_version": PERCEPTION_SCHEMA_VERSION, "kind": kind, "object_id": rec.object_id,
        "video_id": rec.video_id, "backend": rec.backend, "fps": rec.fps, "frames": frames,
        "frame": rec.frame, "keypoint_order": "mano", "extra": extra}, 0)  # fmt: skip


def _arrays(w: McapWriter, ns: str, arrays: dict[str, np.ndarray]) -> None:
    for name, arr in arrays.items():
        arr = np.asarray(arr)
        w.add_json(f"/{ns}/arrays", "gen2real.NDArray", encode_ndarray(name, arr), 0)


def _read_arrays(r: McapReader, ns: str) -> dict[str, np.ndarray]:
    return {m.value["name"]: decode_ndarray(m.value) for m in r.messages([f"/{ns}/arrays"])}


def _validated(kind: str, post_init, rec) -> None:
    """Run the trajectory's own checks; a failure is this record's :class:`SchemaError`."""
    try:
        post_init(rec)
    except TrajectoryError as exc:
        raise SchemaError(f"{kind} record: {exc}") from None


@dataclass(frozen=True, eq=False, kw_only=True)
class HandTrajectoryRecord(HandTrajectory):
    """A parsed human hand: a :class:`~gen2real.trajectory.HandTrajectory` (wrist, MANO pose,
    keypoints, ``valid``, ``confidence``, the fixed ``scale``, in ``frame``) with its provenance:
    the ``object_id`` and ``video_id`` it was parsed from, the parser ``backend`` and its
    per-frame diagnostics in ``extra`` (JSON)."""

    object_id: str
    video_id: str
    backend: str
    extra: dict[str, Any] = field(default_factory=dict)

    _ARRAYS: ClassVar[tuple[str, ...]] = ("global_orient", "transl", "pose", "keypoints", "valid", "confidence")

    def __post_init__(self) -> None:
        _validated("HandTrajectory", HandTrajectory.__post_init__, self)

    @classmethod
    def from_trajectory(cls, hand: HandTrajectory, *, object_id: str, video_id: str, backend: str,
                        extra: dict[str, Any] | None = None) -> HandTrajectoryRecord:  # fmt: skip
        """The record of ``hand`` (the one conversion from the library's type)."""
        parts = {f.name: getattr(hand, f.name) for f in fields(HandTrajectory)}
        return cls(**parts, object_id=object_id, video_id=video_id, backend=backend, extra=dict(extra or {}))

    def trajectory(self) -> HandTrajectory:
        """The hand alone, without the provenance (the one conversion to the library's type)."""
        return HandTrajectory(**{f.name: getattr(self, f.name) for f in fields(HandTrajectory)})

    def _arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(getattr(self, k)) for k in self._ARRAYS}

    def write_channels(self, w: McapWriter, parent: str) -> None:
        for i in range(self.frames):
            t = _ns(i, self.fps)
            w.add_json("/hand/state", "gen2real.HandState", hand_state(self, i, confidence=True), t)
            if self.valid[i]:
                w.add_protobuf(
                    "/hand/skeleton", fx.skeleton_update("hand", parent, t, self.keypoints[i], HAND_EDGES), t
                )

    def write_mcap(self, path: Path, provenance: dict[str, Any], config: dict[str, Any]) -> None:
        prov = {**provenance, "artifact_type": "HandTrajectory", "schema_version": PERCEPTION_SCHEMA_VERSION}
        with McapWriter(path) as w:
            _write_provenance(w, prov, config)
            _info(w, "hand", "HandTrajectory", self, self.frames, {"scale": self.scale, **self.extra})
            _arrays(w, "hand", self._arrays())
            parent = CAMERA if self.frame == "camera" else WORLD
            self.write_channels(w, parent)
            for i, wrist in enumerate(self.wrist_poses()):
                t = _ns(i, self.fps)
                w.add_protobuf("/tf", fx.frame_transforms([(parent, "wrist", wrist)], t), t)

    @classmethod
    def from_parts(cls, info: dict[str, Any], arrays: dict[str, np.ndarray]) -> HandTrajectoryRecord:
        extra = dict(info.get("extra", {}))
        scale = float(extra.pop("scale", 1.0))
        return cls(object_id=info["object_id"], video_id=info["video_id"], backend=info["backend"],
                   fps=float(info["fps"]), frame=info["frame"], global_orient=arrays["global_orient"],
                   transl=arrays["transl"], pose=arrays["pose"], keypoints=arrays["keypoints"], scale=scale,
                   valid=arrays["valid"].astype(bool), confidence=arrays["confidence"], extra=extra)  # fmt: skip

    @classmethod
    def read_mcap(cls, path: Path) -> HandTrajectoryRecord:
        with McapReader(path) as r:
            _read_version(r, "HandTrajectory")
            return cls.from_parts(r.one("/hand/info").value, _read_arrays(r, "hand"))


@dataclass(frozen=True, eq=False, kw_only=True)
class ObjectTrajectoryRecord(ObjectTrajectory):
    """A parsed object: an :class:`~gen2real.trajectory.ObjectTrajectory` (``T_object`` (T, 4, 4)
    the object's pose in ``frame``, ``valid``, the registration ``fitness``) with its provenance:
    ``object_id``, ``video_id``, the tracker ``backend`` and its diagnostics in ``extra`` (JSON)."""

    object_id: str
    video_id: str
    backend: str
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _validated("ObjectTrajectory", ObjectTrajectory.__post_init__, self)

    @classmethod
    def from_trajectory(cls, obj: ObjectTrajectory, *, object_id: str, video_id: str, backend: str,
                        extra: dict[str, Any] | None = None) -> ObjectTrajectoryRecord:  # fmt: skip
        """The record of ``obj`` (the one conversion from the library's type)."""
        parts = {f.name: getattr(obj, f.name) for f in fields(ObjectTrajectory)}
        return cls(**parts, object_id=object_id, video_id=video_id, backend=backend, extra=dict(extra or {}))

    def trajectory(self) -> ObjectTrajectory:
        """The object alone, without the provenance (the one conversion to the library's type)."""
        return ObjectTrajectory(**{f.name: getattr(self, f.name) for f in fields(ObjectTrajectory)})

    def write_channels(self, w: McapWriter, parent: str) -> None:
        for i in range(self.frames):
            t = _ns(i, self.fps)
            w.add_protobuf("/object/pose", fx.pose_in_frame(self.T_object[i], parent, t), t)

    def write_mcap(self, path: Path, provenance: dict[str, Any], config: dict[str, Any]) -> None:
        prov = {**provenance, "artifact_type": "ObjectTrajectory", "schema_version": PERCEPTION_SCHEMA_VERSION}
        with McapWriter(path) as w:
            _write_provenance(w, prov, config)
            _info(w, "object", "ObjectTrajectory", self, self.frames, self.extra)
            _arrays(w, "object", {"T_object": self.T_object, "valid": self.valid, "fitness": self.fitness})
            parent = CAMERA if self.frame == "camera" else WORLD
            self.write_channels(w, parent)
            for i in range(self.frames):
                t = _ns(i, self.fps)
                w.add_protobuf("/tf", fx.frame_transforms([(parent, OBJECT, self.T_object[i])], t), t)

    @classmethod
    def from_parts(cls, info: dict[str, Any], arrays: dict[str, np.ndarray]) -> ObjectTrajectoryRecord:
        return cls(object_id=info["object_id"], video_id=info["video_id"], backend=info["backend"],
                   fps=float(info["fps"]), frame=info["frame"], T_object=arrays["T_object"],
                   valid=arrays["valid"].astype(bool), fitness=arrays["fitness"], extra=dict(info.get("extra", {})))  # fmt: skip  # noqa: E501

    @classmethod
    def read_mcap(cls, path: Path) -> ObjectTrajectoryRecord:
        with McapReader(path) as r:
            _read_version(r, "ObjectTrajectory")
            return cls.from_parts(r.one("/object/info").value, _read_arrays(r, "object"))


@dataclass(frozen=True, eq=False)
class InteractionTrajectoryRecord:
    """Hand and object in the Scene's world frame, per frame, with validity masks, the
    estimated camera of each frame and the observed clouds (world frame, float32).

    ``hand`` and ``object`` are world-frame trajectory records (each a
    :class:`~gen2real.trajectory.HandTrajectory` / :class:`~gen2real.trajectory.ObjectTrajectory`
    with the backend that parsed it); ``times`` (T,) s are theirs."""

    object_id: str
    video_id: str
    backend: str
    fps: float
    times: np.ndarray  # (T,)
    hand: HandTrajectoryRecord  # frame "world"
    object: ObjectTrajectoryRecord  # frame "world"
    T_world_camera: np.ndarray  # (T, 4, 4)
    hand_points: tuple[np.ndarray, ...]
    object_points: tuple[np.ndarray, ...]
    alignment: dict[str, Any] = field(default_factory=dict)
    frame: str = "world"
    #: ``(name, HandTrajectory, ObjectTrajectory)`` drawn beside the trajectory (world frame, same frames)
    overlays: tuple[tuple[str, HandTrajectory, ObjectTrajectory], ...] = ()

    def __post_init__(self) -> None:
        n = len(self.times)
        for name, hand, obj in self.overlays:
            if not name.isidentifier() or hand.frames != n or obj.frames != n or hand.frame != "world" \
                    or obj.frame != "world":  # fmt: skip
                raise SchemaError(f"InteractionTrajectory overlay {name!r} must be a world-frame pair of {n} frames")
        if self.hand.frames != n or self.object.frames != n or np.asarray(self.T_world_camera).shape != (n, 4, 4):
            raise SchemaError(f"InteractionTrajectory parts disagree on the frame count ({n})")
        if self.hand.frame != "world" or self.object.frame != "world":
            raise SchemaError("InteractionTrajectory holds world-frame hand and object trajectories")
        if not (self.hand.fps == self.object.fps == float(self.fps)) or not np.allclose(self.times, self.hand.times):
            raise SchemaError(
                f"InteractionTrajectory's times ({self.fps} fps) disagree with its hand's and object's "
                f"({self.hand.fps}, {self.object.fps} fps)"
            )
        if len(self.hand_points) != n or len(self.object_points) != n:
            raise SchemaError("InteractionTrajectory needs one hand and one object cloud per frame")
        _finite("InteractionTrajectory.T_world_camera", np.asarray(self.T_world_camera))

    @classmethod
    def from_trajectories(cls, hand: HandTrajectory, obj: ObjectTrajectory, *, object_id: str, video_id: str,
                          backend: str, hand_backend: str, object_backend: str, T_world_camera: np.ndarray,
                          hand_points, object_points, alignment: dict[str, Any] | None = None,
                          hand_extra: dict[str, Any] | None = None,
                          object_extra: dict[str, Any] | None = None,
                          overlays: tuple = ()) -> InteractionTrajectoryRecord:  # fmt: skip
        """The record of a world-frame ``hand`` and ``obj`` (the one conversion from the library's
        types): ``T_world_camera`` (T, 4, 4) the estimated camera of each frame, the observed
        ``hand_points`` and ``object_points`` (one (N, 3) world-frame cloud per frame)."""
        ids = {"object_id": object_id, "video_id": video_id}
        h = HandTrajectoryRecord.from_trajectory(hand, **ids, backend=hand_backend, extra=hand_extra)
        o = ObjectTrajectoryRecord.from_trajectory(obj, **ids, backend=object_backend, extra=object_extra)
        return cls(**ids, backend=backend, fps=hand.fps, times=hand.times, hand=h, object=o,
                   T_world_camera=np.asarray(T_world_camera, dtype=np.float64), hand_points=tuple(hand_points),
                   object_points=tuple(object_points), alignment=dict(alignment or {}),
                   overlays=tuple(overlays))  # fmt: skip

    def write_mcap(self, path: Path, provenance: dict[str, Any], config: dict[str, Any]) -> None:
        prov = {**provenance, "artifact_type": "InteractionTrajectory", "schema_version": PERCEPTION_SCHEMA_VERSION}
        n = len(self.times)
        with McapWriter(path) as w:
            _write_provenance(w, prov, config)
            _info(w, "interaction", "InteractionTrajectory", self, n, {
                "alignment": self.alignment, "scale": self.hand.scale, "hand_backend": self.hand.backend,
                "object_backend": self.object.backend, "hand_extra": self.hand.extra,
                "object_extra": self.object.extra,
                "overlays": [{"name": n, "scale": h.scale} for n, h, _ in self.overlays]})  # fmt: skip
            _arrays(w, "interaction", {"times": self.times, "T_world_camera": self.T_world_camera,
                                       **{f"hand.{k}": v for k, v in self.hand._arrays().items()},
                                       "object.T_object": self.object.T_object, "object.valid": self.object.valid,
                                       "object.fitness": self.object.fitness, **self._overlay_arrays()})  # fmt: skip
            self.hand.write_channels(w, WORLD)
            self.object.write_channels(w, WORLD)
            wrists = self.hand.wrist_poses()
            for i in range(n):
                t = _ns(i, self.fps)
                w.add_protobuf("/tf", fx.frame_transforms([
                    (WORLD, CAMERA, self.T_world_camera[i]), (WORLD, OBJECT, self.object.T_object[i]),
                    (WORLD, "wrist", wrists[i])], t), t)  # fmt: skip
                w.add_protobuf("/hand/points", fx.point_cloud(self.hand_points[i], WORLD, t), t)
                w.add_protobuf("/object/points", fx.point_cloud(self.object_points[i], WORLD, t), t)
            for name, hand, obj in self.overlays:
                self._write_overlay(w, name, hand, obj)

    _TRACKS: ClassVar[tuple[str, ...]] = ("global_orient", "transl", "pose", "keypoints", "valid", "confidence")

    def _overlay_arrays(self) -> dict[str, np.ndarray]:
        out = {}
        for name, hand, obj in self.overlays:
            out.update({f"overlay.{name}.hand.{k}": np.asarray(getattr(hand, k)) for k in self._TRACKS})
            out.update({f"overlay.{name}.object.T_object": obj.T_object, f"overlay.{name}.object.valid": obj.valid,
                        f"overlay.{name}.object.fitness": obj.fitness})  # fmt: skip
        return out

    def _write_overlay(self, w: McapWriter, name: str, hand: HandTrajectory, obj: ObjectTrajectory) -> None:
        wrists = hand.wrist_poses()
        for i in range(len(self.times)):
            t = _ns(i, self.fps)
            w.add_json(f"/{name}/hand/state", "gen2real.HandState", hand_state(hand, i, confidence=True), t)
            w.add_protobuf(f"/{name}/hand/skeleton",
                           fx.skeleton_update(f"{name}_hand", WORLD, t, hand.keypoints[i], HAND_EDGES), t)  # fmt: skip
            w.add_protobuf(f"/{name}/object/pose", fx.pose_in_frame(obj.T_object[i], WORLD, t), t)
            w.add_protobuf("/tf", fx.frame_transforms([(WORLD, f"{name}/wrist", wrists[i]),
                                                       (WORLD, f"{name}/object", obj.T_object[i])], t), t)  # fmt: skip

    @classmethod
    def read_mcap(cls, path: Path) -> InteractionTrajectoryRecord:
        with McapReader(path) as r:
            _read_version(r, "InteractionTrajectory")
            info = r.one("/interaction/info").value
            arrays = _read_arrays(r, "interaction")
            hand_pts = tuple(fx.decode_point_cloud(m.value) for m in r.messages(["/hand/points"]))
            obj_pts = tuple(fx.decode_point_cloud(m.value) for m in r.messages(["/object/points"]))
        extra = info["extra"]
        base = {k: info[k] for k in ("object_id", "video_id", "fps")}
        hand = HandTrajectoryRecord.from_parts(
            {**base, "backend": extra["hand_backend"], "frame": "world", "extra": {"scale": extra["scale"], **extra["hand_extra"]}},  # noqa: E501
            {k.split(".", 1)[1]: v for k, v in arrays.items() if k.startswith("hand.")},
        )  # fmt: skip
        obj = ObjectTrajectoryRecord.from_parts(
            {**base, "backend": extra["object_backend"], "frame": "world", "extra": extra["object_extra"]},
            {k.split(".", 1)[1]: v for k, v in arrays.items() if k.startswith("object.")},
        )
        overlays = []
        for o in extra.get("overlays", []):
            pre = f"overlay.{o['name']}."
            h = {k: arrays[pre + "hand." + k] for k in cls._TRACKS}
            overlays.append((o["name"],
                             HandTrajectory(h["global_orient"], h["transl"], h["pose"], h["keypoints"],
                                            float(info["fps"]), "world", h["valid"].astype(bool), h["confidence"],
                                            float(o["scale"])),
                             ObjectTrajectory(arrays[pre + "object.T_object"], float(info["fps"]), "world",
                                              arrays[pre + "object.valid"].astype(bool),
                                              arrays[pre + "object.fitness"])))  # fmt: skip
        return cls(object_id=info["object_id"], video_id=info["video_id"], backend=info["backend"],
                   fps=float(info["fps"]), times=arrays["times"], hand=hand, object=obj,
                   T_world_camera=arrays["T_world_camera"], hand_points=hand_pts, object_points=obj_pts,
                   alignment=extra["alignment"], overlays=tuple(overlays))  # fmt: skip
