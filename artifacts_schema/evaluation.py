"""Policy (stage 7) and EvalReport (stage 8) records.

A Policy artifact holds ``policy.zip`` (stable-baselines3 PPO), ``vecnormalize.pkl`` (its
observation statistics), ``learning_curve.csv`` / ``.png``; the manifest has the training
figures. An EvalReport holds ``trials.parquet`` (one row per trial and variant),
``success.png`` and ``rollouts.mcap``: ``/eval/info`` (gen2real.EvalInfo, t=0), then each
recorded rollout one after another in time: ``/rollout/joint_states`` (gen2real.JointState),
``/rollout/contact_forces`` (gen2real.ContactForces) and ``/tf`` (world → ``rollout/wrist``,
world → ``rollout/object``, world → ``rollout/object_reference``, world → ``rollout/wrist_anchor``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from artifacts_schema import foxglove as fx
from artifacts_schema.errors import SchemaError
from artifacts_schema.mcap_io import McapReader, McapWriter
from artifacts_schema.scene import WORLD, _read_version, _write_provenance

EVAL_REPORT_SCHEMA_VERSION = 1
POLICY_SCHEMA_VERSION = 1


def write_rollouts_mcap(path: Path, info: dict[str, Any], rollouts: list[dict], provenance: dict[str, Any],
                        config: dict[str, Any]) -> None:  # fmt: skip
    """``rollouts``: dicts from :func:`gen2real.control.evaluate.record_rollout`."""
    prov = {**provenance, "artifact_type": "EvalReport", "schema_version": EVAL_REPORT_SCHEMA_VERSION}
    t0, index = 0.0, []
    for i, ro in enumerate(rollouts):
        index.append({"index": i, "variant": ro["mode"], "t0": t0, "steps": len(ro["steps"]), "success": ro["success"]})
        t0 += ro["dt"] * (len(ro["steps"]) + 5)
    with McapWriter(path) as w:
        _write_provenance(w, prov, config)
        w.add_json("/eval/info", "gen2real.EvalInfo", {"schema_version": EVAL_REPORT_SCHEMA_VERSION, **info,
                                                       "rollouts": index}, 0)  # fmt: skip
        for i, ro in enumerate(rollouts):
            for k, s in enumerate(ro["steps"]):
                if not all(np.all(np.isfinite(np.asarray(v))) for v in s.values()):
                    raise SchemaError(f"rollout {i} step {k} holds NaN or Inf")
                t = round((index[i]["t0"] + ro["dt"] * (k + 1)) * 1e9)
                w.add_json(
                    "/rollout/joint_states",
                    "gen2real.JointState",
                    {"frame": k, "name": list(ro["joint_names"]), "position": s["q"], "actuator": [], "command": []},
                    t,
                )
                w.add_json("/rollout/contact_forces", "gen2real.ContactForces", {
                    "rollout": i, "step": k, "name": list(ro["tip_names"]), "force": s["tip_forces"],
                    "reward": float(s["reward"])}, t)  # fmt: skip
                w.add_protobuf("/tf", fx.frame_transforms([
                    (WORLD, "rollout/wrist", s["T_wrist"]), (WORLD, "rollout/object", s["T_object"]),
                    (WORLD, "rollout/object_reference", s["T_object_ref"]),
                    (WORLD, "rollout/wrist_anchor", s["T_wrist_ref"])], t), t)  # fmt: skip


def read_eval_info(path: Path) -> dict[str, Any]:
    with McapReader(path) as r:
        _read_version(r, "EvalReport")
        return r.one("/eval/info").value
