"""The physics step's parts compared on one stored refinement (``gen2real piom physics ID``).

Reruns the stage's network on the parsed trajectory that a ``piom`` InteractionTrajectory was
refined from, then applies the physics step (:mod:`gen2real.piom.physics`) with its parts switched
on one after another, and scores each against the run's GroundTruth when it has one. No task
imports this module, so it is in no cache key.
"""

from __future__ import annotations

import time

import numpy as np

#: row label → the ``piom.physics`` switches it sets (None: the network's output as it is)
VARIANTS: dict[str, dict[str, bool] | None] = {
    "Network alone": None,
    "+ translation only": {"open_fingers": False, "keep_contact": False},
    "+ translation + contacts kept": {"open_fingers": False},
    "+ fingers out + translation": {"keep_contact": False},
    "+ all three": {},
}


def wrist_error_after_grasp_mm(hand, obj, gt_hand, gt_obj) -> float:
    """mm, the wrist's mean distance from the truth's in the object's frame (where a grasp is
    judged) from the GroundTruth's grasp frame (:func:`~gen2real.piom.refine.grasp_frame`) on."""
    from gen2real.piom.refine import grasp_frame

    def in_object(h, o):
        R, t = o.T_object[:, :3, :3], o.T_object[:, :3, 3]
        return np.einsum("tji,tj->ti", R, h.transl - t)

    k = grasp_frame(gt_hand, gt_obj)
    return float(np.linalg.norm(in_object(hand, obj)[k:] - in_object(gt_hand, gt_obj)[k:], axis=1).mean() * 1e3)


def compare_physics(store, artifact_id: str, cfg) -> list[dict]:
    """One row per :data:`VARIANTS` entry (and the GroundTruth's own, when the run has one) for the
    stored ``piom`` InteractionTrajectory ``artifact_id``; ``cfg``: the run's PIOMConfig (its
    physics settings are the base each row changes).

    Raises:
        ValueError: the artifact is not a stage-5 (piom) InteractionTrajectory.
    """
    from artifacts_schema import CollisionAssetRecord, GroundTruthRecord, SceneRecord
    from artifacts_schema.perception import InteractionTrajectoryRecord
    from gen2real.hand import HandModel
    from gen2real.objects import ObjectCatalog
    from gen2real.objects.sdf import GridSDF
    from gen2real.perception.object_track import sample_model
    from gen2real.piom.data import object_asset
    from gen2real.piom.metrics import physical_metrics, trajectory_errors
    from gen2real.piom.physics import physics_step
    from gen2real.piom.refine import refine_with_model
    from gen2real.piom.train import load_checkpoint
    from gen2real.piom.weights import resolve_weights

    manifest = store.get(artifact_id).manifest
    if manifest.stage != "piom" or "interaction" not in manifest.config:
        raise ValueError(f"{artifact_id} is the {manifest.type} of stage {manifest.stage!r}, not a piom refinement")
    refs = manifest.config
    it = store.read(refs["interaction"]["id"], InteractionTrajectoryRecord)
    scene = store.read(refs["scene"]["id"], SceneRecord)
    parts = store.read(scene.collision_asset_id, CollisionAssetRecord).parts
    gt = store.read(refs["ground_truth"]["id"], GroundTruthRecord) if refs.get("ground_truth") else None
    sdf = GridSDF(parts, spacing=cfg.data.sdf_spacing_m)
    hand_model = HandModel(n_points=cfg.model.hand_points)
    mesh = ObjectCatalog().get(it.object_id).load_mesh()
    path, _ = resolve_weights(cfg.weights, store)
    model = load_checkpoint(path, expect=cfg.model)
    asset = object_asset(
        it.object_id, mesh.vertices, mesh.faces, model.cfg.object_points, model.cfg.object_keypoints, seed=0
    )
    parsed = (it.hand.trajectory(), it.object.trajectory())
    hand, obj = refine_with_model(*parsed, model, asset)
    model_points = sample_model(mesh.vertices, mesh.faces, 2000, 0)[0]

    def score(label: str, h, o, seconds: float | None) -> dict:
        row: dict = {"variant": label, "step_ms": None if seconds is None else seconds * 1e3}
        truth = (gt.hand_clean, gt.object_clean) if gt is not None else (None, None)
        phys = physical_metrics(h, o, sdf, hand_model, *truth)
        row["penetration_mm"] = phys["penetration_mm"]
        row["contact_distance_mm"] = phys["contact_distance_mm"]
        if gt is not None:
            row["mpjpe_mm"] = trajectory_errors(h, o, *truth, model_points)["mpjpe_mm"]
            row["wrist_after_grasp_mm"] = wrist_error_after_grasp_mm(h, o, *truth)
        return row

    rows = []
    for label, switches in VARIANTS.items():
        if switches is None:
            rows.append(score(label, hand, obj, None))
            continue
        physics = cfg.physics.model_copy(
            update={"depenetrate": True, "open_fingers": True, "keep_contact": True, **switches}
        )
        t0 = time.perf_counter()
        refined, _ = physics_step(hand, obj, sdf, hand_model, physics, parsed=parsed)
        rows.append(score(label, refined, obj, time.perf_counter() - t0))
    if gt is not None:
        rows.append(score("GroundTruth", gt.hand_clean, gt.object_clean, None))
    return rows


def markdown(rows: list[dict]) -> str:
    """The rows as a markdown table (mm; ms for the step)."""
    cols = [c for c in ("mpjpe_mm", "penetration_mm", "contact_distance_mm", "wrist_after_grasp_mm", "step_ms")
            if any(r.get(c) is not None for r in rows)]  # fmt: skip
    names = {"mpjpe_mm": "MPJPE", "penetration_mm": "Penetration", "contact_distance_mm": "Contact dist.",
             "wrist_after_grasp_mm": "Wrist after the grasp", "step_ms": "Step (ms)"}  # fmt: skip
    lines = ["| Variant | " + " | ".join(names[c] for c in cols) + " |", "|---|" + "---|" * len(cols)]
    for r in rows:
        cells = ["" if r.get(c) is None else f"{r[c]:.2f}" for c in cols]
        lines.append(f"| {r['variant']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
