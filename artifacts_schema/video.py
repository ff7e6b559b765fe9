"""Video (stage 1) and GroundTruth records, and their MCAP layout.

Video MCAP (``video.mcap``): ``/video/info`` (gen2real.VideoInfo, t=0), ``/camera/calibration``
(t=0), ``/camera/rgb`` (foxglove.RawImage rgb8, one per frame at t = frame / fps), ``/tf``
(world→camera, the nominal camera).

GroundTruth MCAP (``ground_truth.mcap``), per frame at t = frame / fps:
``/gt/hand/clean`` and ``/gt/hand/rendered`` (gen2real.HandState), ``/gt/hand/skeleton``
(foxglove.SceneUpdate lines, rendered hand), ``/tf`` (world→object, world→camera as rendered,
world→wrist), ``/gt/depth`` (foxglove.RawImage 32FC1, metres); once at t=0: ``/gt/info``
(gen2real.GroundTruthInfo) and ``/gt/arrays`` (gen2real.NDArray, one message per array:
``T_world_object_clean``, ``T_world_object_rendered``, ``T_world_camera``, ``object_scale``,
``grasped``, ``phase``, ``times``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from artifacts_schema import foxglove as fx
from artifacts_schema.errors import SchemaError
from artifacts_schema.mcap_io import McapReader, McapWriter, decode_ndarray, encode_ndarray
from artifacts_schema.scene import CAMERA, OBJECT, WORLD, CameraModel, _mat4, _read_version, _write_provenance
from gen2real.trajectory import HandTrajectory, ObjectTrajectory

VIDEO_SCHEMA_VERSION = 1
GROUND_TRUTH_SCHEMA_VERSION = 1
HAND_EDGES = [(0, 1), (1, 2), (2, 3), (3, 17), (0, 4), (4, 5), (5, 6), (6, 18), (0, 7), (7, 8), (8, 9), (9, 20),
              (0, 10), (10, 11), (11, 12), (12, 19), (0, 13), (13, 14), (14, 15), (15, 16)]  # fmt: skip


def _ns(frame: int, fps: float) -> int:
    return round(frame * 1e9 / fps)


@dataclass(frozen=True)
class VideoRecord:
    """A hand-object video: ``rgb`` (T, H, W, 3) uint8 at ``fps``, with the nominal camera."""

    object_id: str
    scene_id: str
    backend: str
    instruction: str | None
    fps: float
    rgb: np.ndarray
    camera: CameraModel
    T_world_camera: np.ndarray

    def __post_init__(self) -> None:
        if self.rgb.ndim != 4 or self.rgb.shape[-1] != 3 or self.rgb.dtype != np.uint8 or len(self.rgb) == 0:
            raise SchemaError(f"video frames must be (T, H, W, 3) uint8 with T >= 1, got {self.rgb.shape}")
        if self.rgb.shape[1:3] != (self.camera.height, self.camera.width):
            raise SchemaError(
                f"frames {self.rgb.shape[1:3]} do not match the camera {self.camera.height}x{self.camera.width}"
            )

    def write_mcap(self, path: Path, provenance: dict[str, Any], config: dict[str, Any]) -> None:
        prov = {**provenance, "artifact_type": "Video", "schema_version": VIDEO_SCHEMA_VERSION}
        with McapWriter(path) as w:
            _write_provenance(w, prov, config)
            w.add_json("/video/info", "gen2real.VideoInfo", {
                "schema_version": VIDEO_SCHEMA_VERSION, "object_id": self.object_id, "scene_id": self.scene_id,
                "backend": self.backend, "instruction": self.instruction, "fps": self.fps,
                "frames": len(self.rgb), "camera": self.camera.as_dict(), "T_world_camera": self.T_world_camera,
            }, 0)  # fmt: skip
            cam = self.camera
            w.add_protobuf("/camera/calibration", fx.camera_calibration(cam.K, cam.width, cam.height, CAMERA, 0), 0)
            w.add_protobuf("/tf", fx.frame_transforms([(WORLD, CAMERA, self.T_world_camera)], 0), 0)
            for i, frame in enumerate(self.rgb):
                t = _ns(i, self.fps)
                w.add_protobuf("/camera/rgb", fx.raw_image(frame, CAMERA, t, "rgb8"), t)

    @classmethod
    def read_mcap(cls, path: Path) -> VideoRecord:
        with McapReader(path) as r:
            _read_version(r, "Video")
            info = r.one("/video/info").value
            frames = [fx.decode_raw_image(m.value) for m in r.messages(["/camera/rgb"])]
        if len(frames) != info["frames"]:
            raise SchemaError(f"{path}: {len(frames)} frames on /camera/rgb, the info says {info['frames']}")
        return cls(
            object_id=info["object_id"], scene_id=info["scene_id"], backend=info["backend"],
            instruction=info["instruction"], fps=float(info["fps"]), rgb=np.stack(frames),
            camera=CameraModel(**info["camera"]), T_world_camera=_mat4(info["T_world_camera"], "T_world_camera"),
        )  # fmt: skip


def hand_state(hand: HandTrajectory, i: int, confidence: bool) -> dict[str, Any]:
    """Frame ``i`` of ``hand`` as a ``gen2real.HandState`` message (with its ``confidence``, or not)."""
    msg = {"frame": i, "valid": bool(hand.valid[i]), "global_orient": hand.global_orient[i], "transl": hand.transl[i],
           "pose": hand.pose[i], "keypoints": hand.keypoints[i], "keypoint_order": "mano"}  # fmt: skip
    if confidence:
        msg["confidence"] = float(hand.confidence[i])
    return msg


def hand_from_states(msgs: list[dict[str, Any]], fps: float, frame: str = "world") -> HandTrajectory:
    """The hand trajectory of a channel of ``gen2real.HandState`` messages, one per frame."""

    def arr(k):
        return np.asarray([m[k] for m in msgs], dtype=np.float64)

    conf = arr("confidence") if msgs and all("confidence" in m for m in msgs) else None
    return HandTrajectory(arr("global_orient"), arr("transl"), arr("pose"), arr("keypoints"), fps, frame,
                          valid=np.asarray([m["valid"] for m in msgs], dtype=bool), confidence=conf)  # fmt: skip


@dataclass(frozen=True, eq=False)
class GroundTruthRecord:
    """What the synthetic demonstrator really rendered. For evaluation and training only.

    ``hand_clean`` / ``hand_rendered``: world-frame :class:`~gen2real.trajectory.HandTrajectory`
    of the planned motion and of the motion as rendered (jittered); ``object_clean`` /
    ``object_rendered`` the object's (:class:`~gen2real.trajectory.ObjectTrajectory`, from
    ``T_world_object_*``). Build one from the trajectories with :meth:`from_trajectories`."""

    object_id: str
    video_id: str
    fps: float
    times: np.ndarray  # (T,)
    hand_clean: HandTrajectory
    hand_rendered: HandTrajectory
    T_world_object_clean: np.ndarray  # (T, 4, 4)
    T_world_object_rendered: np.ndarray  # (T, 4, 4)
    T_world_camera: np.ndarray  # (T, 4, 4) true camera per frame
    object_scale: np.ndarray  # (T,)
    grasped: np.ndarray  # (T,) bool
    phase: np.ndarray  # (T,) int
    depth: np.ndarray  # (T, H, W) float32 metres
    strategy: dict[str, Any]
    grasp: dict[str, Any]
    shape: dict[str, Any]
    defects: dict[str, Any]

    _ARRAYS = ("times", "T_world_object_clean", "T_world_object_rendered", "T_world_camera", "object_scale",
               "grasped", "phase")  # fmt: skip

    def __post_init__(self) -> None:
        n = len(self.times)
        for name in ("hand_clean", "hand_rendered"):
            hand = getattr(self, name)
            if not isinstance(hand, HandTrajectory) or hand.frame != "world" or hand.frames != n:
                raise SchemaError(f"GroundTruth.{name} must be a world-frame HandTrajectory of {n} frames")
            if hand.fps != float(self.fps) or not np.allclose(self.times, hand.times):
                raise SchemaError(f"GroundTruth.{name} is at {hand.fps} fps, the record's times at {self.fps}")
        shapes = {"T_world_object_clean": (n, 4, 4), "T_world_object_rendered": (n, 4, 4),
                  "T_world_camera": (n, 4, 4), "object_scale": (n,), "grasped": (n,), "phase": (n,)}  # fmt: skip
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise SchemaError(f"GroundTruth.{name} must have shape {shape}, got {np.shape(getattr(self, name))}")
        if np.ndim(self.depth) != 3 or len(self.depth) != n:
            raise SchemaError(f"GroundTruth.depth must be (T={n}, H, W) metres, got {np.shape(self.depth)}")

    @classmethod
    def from_trajectories(cls, *, object_id: str, video_id: str, hand_clean: HandTrajectory,
                          hand_rendered: HandTrajectory, object_clean: ObjectTrajectory,
                          object_rendered: ObjectTrajectory, T_world_camera: np.ndarray, object_scale: np.ndarray,
                          grasped: np.ndarray, phase: np.ndarray, depth: np.ndarray, strategy: dict[str, Any],
                          grasp: dict[str, Any], shape: dict[str, Any],
                          defects: dict[str, Any]) -> GroundTruthRecord:  # fmt: skip
        """The record of the demonstrator's world-frame trajectories (the one conversion from the
        library's types); its timing is theirs."""
        for name, obj in (("object_clean", object_clean), ("object_rendered", object_rendered)):
            if obj.frame != "world" or obj.fps != hand_clean.fps:
                raise SchemaError(f"GroundTruth.{name} must be a world-frame ObjectTrajectory at {hand_clean.fps} fps")
        return cls(object_id=object_id, video_id=video_id, fps=hand_clean.fps, times=hand_clean.times,
                   hand_clean=hand_clean, hand_rendered=hand_rendered, T_world_object_clean=object_clean.T_object,
                   T_world_object_rendered=object_rendered.T_object, T_world_camera=T_world_camera,
                   object_scale=object_scale, grasped=grasped, phase=phase, depth=depth, strategy=strategy,
                   grasp=grasp, shape=shape, defects=defects)  # fmt: skip

    @property
    def object_clean(self) -> ObjectTrajectory:
        """The object as planned (world frame; exact, so valid with fitness 1 in every frame)."""
        return ObjectTrajectory(self.T_world_object_clean, self.fps, "world")

    @property
    def object_rendered(self) -> ObjectTrajectory:
        """The object as rendered (world frame, drift included)."""
        return ObjectTrajectory(self.T_world_object_rendered, self.fps, "world")

    def write_mcap(self, path: Path, provenance: dict[str, Any], config: dict[str, Any]) -> None:
        prov = {**provenance, "artifact_type": "GroundTruth", "schema_version": GROUND_TRUTH_SCHEMA_VERSION}
        with McapWriter(path) as w:
            _write_provenance(w, prov, config)
            w.add_json("/gt/info", "gen2real.GroundTruthInfo", {
                "schema_version": GROUND_TRUTH_SCHEMA_VERSION, "object_id": self.object_id, "video_id": self.video_id,
                "fps": self.fps, "frames": len(self.times), "strategy": self.strategy, "grasp": self.grasp,
                "shape": self.shape, "defects": self.defects,
            }, 0)  # fmt: skip
            for name in self._ARRAYS:
                arr = np.asarray(getattr(self, name))
                arr = arr.astype(np.int64) if arr.dtype.kind in "iub" and arr.dtype != bool else arr
                w.add_json("/gt/arrays", "gen2real.NDArray", encode_ndarray(name, arr), 0)
            wrists = self.hand_rendered.wrist_poses()
            for i in range(len(self.times)):
                t = _ns(i, self.fps)
                w.add_json("/gt/hand/clean", "gen2real.HandState", hand_state(self.hand_clean, i, False), t)
                w.add_json("/gt/hand/rendered", "gen2real.HandState", hand_state(self.hand_rendered, i, False), t)
                w.add_protobuf(
                    "/gt/hand/skeleton",
                    fx.skeleton_update("hand", WORLD, t, self.hand_rendered.keypoints[i], HAND_EDGES),
                    t,
                )
                w.add_protobuf("/tf", fx.frame_transforms([
                    (WORLD, OBJECT, self.T_world_object_rendered[i]), (WORLD, CAMERA, self.T_world_camera[i]),
                    (WORLD, "wrist", wrists[i])], t), t)  # fmt: skip
                w.add_protobuf("/gt/depth", fx.raw_image(self.depth[i], CAMERA, t, "32FC1"), t)

    @classmethod
    def read_mcap(cls, path: Path) -> GroundTruthRecord:
        with McapReader(path) as r:
            _read_version(r, "GroundTruth")
            info = r.one("/gt/info").value
            arrays = {m.value["name"]: decode_ndarray(m.value) for m in r.messages(["/gt/arrays"])}
            clean = [m.value for m in r.messages(["/gt/hand/clean"])]
            rendered = [m.value for m in r.messages(["/gt/hand/rendered"])]
            depth = np.stack([fx.decode_raw_image(m.value) for m in r.messages(["/gt/depth"])])
        return cls(
            object_id=info["object_id"], video_id=info["video_id"], fps=float(info["fps"]),
            times=arrays["times"], hand_clean=hand_from_states(clean, float(info["fps"])),
            hand_rendered=hand_from_states(rendered, float(info["fps"])),
            T_world_object_clean=arrays["T_world_object_clean"],
            T_world_object_rendered=arrays["T_world_object_rendered"], T_world_camera=arrays["T_world_camera"],
            object_scale=arrays["object_scale"], grasped=arrays["grasped"].astype(bool),
            phase=arrays["phase"].astype(int), depth=depth, strategy=info["strategy"], grasp=info["grasp"],
            shape=info["shape"], defects=info.get("defects", {}),
        )  # fmt: skip
