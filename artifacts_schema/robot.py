"""RobotTrajectory (stage 6, retarget) record and its MCAP layout.

``robot_trajectory.mcap``: once at t=0, ``/robot/info`` (gen2real.RobotTrajectoryInfo) and
``/robot/arrays`` (gen2real.NDArray, one message per array: ``times``, ``T_world_wrist``,
``joints``, ``actuators``, ``tips``, ``tip_targets``, ``tip_error``; the exact float64 values);
per frame at t = frame / fps, ``/robot/joint_states`` (gen2real.JointState) and ``/tf``
(world → ``robot/wrist``, then every link frame from its parent: Foxglove's 3D panel draws the
hand's frames), ``/robot/tips`` (foxglove.SceneUpdate: lines from each robot fingertip to its
human target, in the world frame).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from artifacts_schema import foxglove as fx
from artifacts_schema.errors import SchemaError
from artifacts_schema.mcap_io import McapReader, McapWriter, decode_ndarray, encode_ndarray
from artifacts_schema.scene import WORLD, _read_version, _write_provenance

ROBOT_TRAJECTORY_SCHEMA_VERSION = 1
WRIST = "robot/wrist"


def link_frame(name: str) -> str:
    return f"robot/{name}"


@dataclass(frozen=True)
class RobotTrajectoryRecord:
    """A robot hand trajectory: wrist SE(3), all joints and the actuator commands per frame."""

    object_id: str
    robot: str
    demo_source: str
    source_id: str
    method: str
    fps: float
    joint_names: tuple[str, ...]
    actuator_names: tuple[str, ...]
    actuated_joints: tuple[str, ...]
    tip_names: tuple[str, ...]
    human_keypoints: tuple[str, ...]
    scale: float
    times: np.ndarray  # (T,)
    T_world_wrist: np.ndarray  # (T, 4, 4)
    joints: np.ndarray  # (T, J)
    actuators: np.ndarray  # (T, A)
    tips: np.ndarray  # (T, K, 3)
    tip_targets: np.ndarray  # (T, K, 3)
    tip_error: np.ndarray  # (T,)
    #: (parent, child) link frames and their parent-relative transforms (T, F, 4, 4), for /tf
    frames_tf: tuple[tuple[str, str], ...] = ()
    T_parent_link: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 4, 4)))

    _ARRAYS = ("times", "T_world_wrist", "joints", "actuators", "tips", "tip_targets", "tip_error")

    def __post_init__(self) -> None:
        T = len(self.times)
        want = {
            "T_world_wrist": (T, 4, 4), "joints": (T, len(self.joint_names)),
            "actuators": (T, len(self.actuator_names)), "tips": (T, len(self.tip_names), 3),
            "tip_targets": (T, len(self.tip_names), 3), "tip_error": (T,),
        }  # fmt: skip
        if T == 0:
            raise SchemaError("a robot trajectory needs at least one frame")
        for name, shape in want.items():
            arr = np.asarray(getattr(self, name))
            if arr.shape != shape:
                raise SchemaError(f"RobotTrajectory.{name} has shape {arr.shape}, expected {shape}")
            if not np.all(np.isfinite(arr)):
                raise SchemaError(f"RobotTrajectory.{name} holds NaN or Inf")
        if len(self.actuated_joints) != len(self.actuator_names) or len(self.human_keypoints) != len(self.tip_names):
            raise SchemaError("actuated_joints / human_keypoints must pair with actuator_names / tip_names")

    def info(self) -> dict[str, Any]:
        return {
            "schema_version": ROBOT_TRAJECTORY_SCHEMA_VERSION, "object_id": self.object_id, "robot": self.robot,
            "demo_source": self.demo_source, "source_id": self.source_id, "method": self.method, "fps": self.fps,
            "frames": len(self.times), "joint_names": list(self.joint_names),
            "actuator_names": list(self.actuator_names), "actuated_joints": list(self.actuated_joints),
            "tip_names": list(self.tip_names), "human_keypoints": list(self.human_keypoints), "scale": self.scale,
            "frames_tf": [list(p) for p in self.frames_tf],
        }  # fmt: skip

    def write_mcap(self, path: Path, provenance: dict[str, Any], config: dict[str, Any]) -> None:
        prov = {**provenance, "artifact_type": "RobotTrajectory", "schema_version": ROBOT_TRAJECTORY_SCHEMA_VERSION}
        with McapWriter(path) as w:
            _write_provenance(w, prov, config)
            w.add_json("/robot/info", "gen2real.RobotTrajectoryInfo", self.info(), 0)
            for name in self._ARRAYS:
                w.add_json(
                    "/robot/arrays", "gen2real.NDArray", encode_ndarray(name, np.asarray(getattr(self, name))), 0
                )
            edges = [(2 * k, 2 * k + 1) for k in range(len(self.tip_names))]
            for i, t_s in enumerate(self.times):
                t = round(float(t_s) * 1e9)
                w.add_json("/robot/joint_states", "gen2real.JointState", {
                    "frame": i, "name": list(self.joint_names), "position": self.joints[i],
                    "actuator": list(self.actuator_names), "command": self.actuators[i],
                    "tip_error": float(self.tip_error[i])}, t)  # fmt: skip
                tfs = [(WORLD, WRIST, self.T_world_wrist[i])]
                tfs += [(p, c, self.T_parent_link[i, f]) for f, (p, c) in enumerate(self.frames_tf)]
                w.add_protobuf("/tf", fx.frame_transforms(tfs, t), t)
                pts = np.stack([self.tips[i], self.tip_targets[i]], axis=1).reshape(-1, 3)
                lines = fx.skeleton_update("tip_errors", WORLD, t, pts, edges, (0.9, 0.2, 0.2, 1.0), 0.002)
                w.add_protobuf("/robot/tips", lines, t)

    @classmethod
    def read_mcap(cls, path: Path) -> RobotTrajectoryRecord:
        with McapReader(path) as r:
            _read_version(r, "RobotTrajectory")
            info = r.one("/robot/info").value
            arrays = {m.value["name"]: decode_ndarray(m.value) for m in r.messages(["/robot/arrays"])}
        missing = [a for a in cls._ARRAYS if a not in arrays]
        if missing:
            raise SchemaError(f"{path}: /robot/arrays lacks {missing}")
        return cls(
            object_id=info["object_id"], robot=info["robot"], demo_source=info["demo_source"],
            source_id=info["source_id"], method=info["method"], fps=float(info["fps"]),
            joint_names=tuple(info["joint_names"]), actuator_names=tuple(info["actuator_names"]),
            actuated_joints=tuple(info["actuated_joints"]), tip_names=tuple(info["tip_names"]),
            human_keypoints=tuple(info["human_keypoints"]), scale=float(info["scale"]),
            frames_tf=tuple(tuple(p) for p in info["frames_tf"]),
            **{a: arrays[a] for a in cls._ARRAYS},
        )  # fmt: skip
