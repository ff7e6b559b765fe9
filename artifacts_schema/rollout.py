"""RolloutLog records (stage 9).

A RolloutLog holds ``trials.parquet`` (one row per trial and variant), ``tracking.png`` (commanded
vs reached wrist, each hand actuator's command and position), ``success.png`` and
``rollout.mcap``: ``/rollout/info`` (gen2real.RolloutInfo, t=0), then each recorded trial one after
another in time: per servo cycle ``/rollout/joint_states`` (gen2real.JointState: the arm's 6 joints
and the hand's actuated joints, position and command), ``/rollout/wrist/commanded`` and
``/rollout/wrist/reached`` (foxglove.PoseInFrame, world); per policy step ``/tf`` (world →
``rollout/wrist``, ``rollout/object``, ``rollout/object_reference``, ``rollout/arm/<link>``,
``camera``), ``/rollout/contact_forces``, and, where frames were rendered, ``/camera/image``
(foxglove.RawImage) with ``/camera/calibration``; ``/safety/events`` (gen2real.SafetyEvent) at the
time of each stop.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from artifacts_schema import foxglove as fx
from artifacts_schema.errors import SchemaError
from artifacts_schema.mcap_io import McapReader, McapWriter
from artifacts_schema.scene import WORLD, _read_version, _write_provenance

ROLLOUT_LOG_SCHEMA_VERSION = 1
CAMERA_FRAME = "camera"
ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")


def _finite(where: str, *values) -> None:
    for v in values:
        if not np.all(np.isfinite(np.asarray(v, dtype=float))):
            raise SchemaError(f"{where} holds NaN or Inf")


def write_rollout_mcap(path: Path, info: dict[str, Any], recorded: list[dict], provenance: dict[str, Any],
                       config: dict[str, Any], K: np.ndarray | None = None,
                       T_world_camera: np.ndarray | None = None) -> None:  # fmt: skip
    """``recorded``: dicts from :func:`gen2real.rollout.loop.record_twin_rollout`."""
    prov = {**provenance, "artifact_type": "RolloutLog", "schema_version": ROLLOUT_LOG_SCHEMA_VERSION}
    t0, index = 0.0, []
    for i, ro in enumerate(recorded):
        end = max([c["t"] for c in ro["cycles"]] + [s["t"] for s in ro["steps"]] + [0.0])
        index.append({"index": i, "variant": ro["mode"], "t0": t0, "cycles": len(ro["cycles"]),
                      "steps": len(ro["steps"]),
                      "success": ro["success"], "safety_rule": (ro["trial"] or {}).get("safety_rule", "")})  # fmt: skip
        t0 += end + 0.5
    events = [{"rollout": i, **e} for i, ro in enumerate(recorded) for e in ro["events"]]
    with McapWriter(path) as w:
        _write_provenance(w, prov, config)
        w.add_json("/rollout/info", "gen2real.RolloutInfo", {"schema_version": ROLLOUT_LOG_SCHEMA_VERSION, **info,
                                                             "events": events, "rollouts": index}, 0)  # fmt: skip
        for i, ro in enumerate(recorded):
            base = index[i]["t0"]
            names = [f"ur5e_{j}" for j in ARM_JOINTS] + [f"hand_{a}" for a in ro["register_names"]]
            for k, c in enumerate(ro["cycles"]):
                _finite(
                    f"rollout {i} cycle {k}", c["q"], c["q_cmd"], c["hand"], c["hand_cmd"], c["wrist"], c["wrist_cmd"]
                )
                t = round((base + c["t"]) * 1e9)
                w.add_json("/rollout/joint_states", "gen2real.JointState", {
                    "frame": k, "name": names, "position": np.concatenate([c["q"], c["hand"]]),
                    "actuator": names, "command": np.concatenate([c["q_cmd"], c["hand_cmd"]])}, t)  # fmt: skip
                w.add_protobuf("/rollout/wrist/commanded", fx.pose_in_frame(c["wrist_cmd"], WORLD, t), t)
                w.add_protobuf("/rollout/wrist/reached", fx.pose_in_frame(c["wrist"], WORLD, t), t)
            for k, s in enumerate(ro["steps"]):
                _finite(f"rollout {i} step {k}", s["q"], s["T_wrist"], s["T_object"], s["tip_forces"])
                t = round((base + s["t"]) * 1e9)
                tfs = [(WORLD, "rollout/wrist", s["T_wrist"]), (WORLD, "rollout/object", s["T_object"]),
                       (WORLD, "rollout/object_reference", s["T_object_ref"])]  # fmt: skip
                tfs += [(WORLD, f"rollout/arm/{j}", T) for j, T in s["T_arm_links"].items()]
                if T_world_camera is not None:
                    tfs.append((WORLD, CAMERA_FRAME, T_world_camera))
                w.add_protobuf("/tf", fx.frame_transforms(tfs, t), t)
                w.add_json("/rollout/contact_forces", "gen2real.ContactForces", {
                    "rollout": i, "step": k, "name": list(ro["tip_names"]), "force": s["tip_forces"],
                    "reward": 0.0}, t)  # fmt: skip
                if k < len(ro["frames"]) and K is not None:
                    img = ro["frames"][k]
                    w.add_protobuf("/camera/calibration", fx.camera_calibration(K, img.shape[1], img.shape[0],
                                                                                CAMERA_FRAME, t), t)  # fmt: skip
                    w.add_protobuf("/camera/image", fx.raw_image(img, CAMERA_FRAME, t, "rgb8"), t)
            for e in ro["events"]:
                t = round((base + float(e["t"])) * 1e9)
                w.add_json("/safety/events", "gen2real.SafetyEvent", {"rollout": i, **e}, t)


def read_rollout_info(path: Path) -> dict[str, Any]:
    with McapReader(path) as r:
        _read_version(r, "RolloutLog")
        return r.one("/rollout/info").value
