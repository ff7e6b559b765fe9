"""Table III's report (`gen2real piom evaluate`'s last task) on a hand-made held-out set: every row
scored on the same sequences against the GroundTruth, a sequence no refiner can take left out of
all rows and named, and the tables the markdown carries."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
import torch

from tests.piom.synthetic import clean_sequence

pytestmark = pytest.mark.smoke

OBJECT = "025_mug"
SHIFT = np.array([0.0, 0.0, 0.01])  # the "parse": the true hand 10 mm too high


def _put(store, record, artifact_type: str) -> str:
    from artifacts_schema import current_version
    from artifacts_schema.registry import payload_file
    from gen2real.store import ArtifactDraft

    with ArtifactDraft(type=artifact_type, schema_version=current_version(artifact_type), stage="test",
                       stage_version="test", backend="test", seed=0) as draft:  # fmt: skip
        record.write_mcap(draft.path(payload_file(artifact_type)), draft.provenance_fields(), draft.config)
        return store.put(draft).ref.id


def _sequence(store, seed: int, hand_valid: bool = True) -> dict:
    from artifacts_schema import GroundTruthRecord
    from artifacts_schema.perception import InteractionTrajectoryRecord

    hand, obj = clean_sequence(np.random.default_rng(seed), 30).trajectories(15.0)
    n = hand.frames
    gt = GroundTruthRecord.from_trajectories(
        object_id=OBJECT, video_id=f"v{seed}", hand_clean=hand, hand_rendered=hand, object_clean=obj,
        object_rendered=obj, T_world_camera=np.repeat(np.eye(4)[None], n, 0), object_scale=np.ones(n),
        grasped=np.zeros(n, bool), phase=np.zeros(n, int), depth=np.zeros((n, 2, 2), np.float32), strategy={},
        grasp={}, shape={}, defects={})  # fmt: skip
    parsed = replace(hand, transl=hand.transl + SHIFT, keypoints=hand.keypoints + SHIFT,
                     valid=np.full(n, hand_valid))  # fmt: skip
    clouds = tuple(np.zeros((3, 3), np.float32) for _ in range(n))
    it = InteractionTrajectoryRecord.from_trajectories(
        parsed, obj, object_id=OBJECT, video_id=f"v{seed}", backend="align", hand_backend="fit",
        object_backend="register", T_world_camera=np.repeat(np.eye(4)[None], n, 0), hand_points=clouds,
        object_points=clouds)  # fmt: skip
    ids = {"interaction": _put(store, it, "InteractionTrajectory"), "ground_truth": _put(store, gt, "GroundTruth")}
    return {"kind": "parsed", "object_id": OBJECT, "strategy": "top_pinch", "seed": seed, **ids}


def _weights(store, seed: int) -> str:
    from gen2real.config.schema import PIOMConfig
    from gen2real.piom.modeling import PIOM
    from gen2real.piom.train import save_checkpoint
    from gen2real.store import ArtifactDraft

    torch.manual_seed(seed)
    with ArtifactDraft(type="PIOMWeights", schema_version=1, stage="test", stage_version="test", backend="full",
                       seed=seed) as draft:  # fmt: skip
        save_checkpoint(draft.path("piom.pt"), PIOM(PIOMConfig().model), {})
        return store.put(draft).ref.id


def test_table_iii_scores_every_row_on_the_same_sequences(home):
    from artifacts_schema.piom import PIOMDatasetRecord
    from gen2real.config.schema import PIOMConfig
    from gen2real.objects import ObjectCatalog
    from gen2real.objects.sdf import GridSDF
    from gen2real.piom.data import object_asset
    from tasks.piom_report import piom_report_task
    from tasks.runtime import Runtime

    runtime = Runtime.create(home)
    store = runtime.store()
    cfg = PIOMConfig()
    mesh = ObjectCatalog().get(OBJECT).load_mesh()
    hull = mesh.convex_hull
    values, lo, hi = GridSDF([(hull.vertices, hull.faces)], spacing=0.01).to_grid()
    asset = object_asset(OBJECT, mesh.vertices, mesh.faces, cfg.model.object_points, cfg.model.object_keypoints)
    objects = {OBJECT: {"points": asset.points, "centres": asset.centres, "sdf": values, "sdf_lo": lo, "sdf_hi": hi}}
    entries = (_sequence(store, 0), _sequence(store, 1), _sequence(store, 2, hand_valid=False))
    ds = PIOMDatasetRecord(kind="test", entries=entries, split={}, perturbation={}, objects=objects)
    test = store.get(_put(store, ds, "PIOMDataset")).ref
    weights = {"full": _weights(store, 0), "no_pgca": _weights(store, 1)}

    ref = piom_report_task.fn(test=test, weights=weights, config=cfg, runtime=runtime)
    art = store.get(ref.id)
    m = art.manifest.metrics
    assert m["sequences"] == 2 and m["skipped"] == 1
    skipped = json.loads(art.path("skipped.json").read_text())
    assert skipped[0]["seed"] == 2 and "found the hand in 0" in skipped[0]["error"]  # the all-invalid one, named
    frame = pd.read_parquet(art.path("table.parquet"))
    # the full model's row before its physics step is a row of its own, not an ablation with a goal
    assert sorted(frame.variant.unique()) == ["Parsed", "full", "full_network", "no_pgca"]
    pen = frame.groupby("variant").penetration_mm.mean()
    assert pen["full"] <= pen["full_network"] + 1e-9
    assert frame.groupby("variant").seed.apply(sorted).map(tuple).nunique() == 1  # the same sequences per row
    # the parse is the truth 10 mm up: every keypoint (and the wrist) off by exactly that, the fingers right
    parsed = frame[frame.variant == "Parsed"]
    assert parsed.mpjpe_mm.to_numpy() == pytest.approx(10.0, abs=1e-6)
    assert parsed.wrist_position_mm.to_numpy() == pytest.approx(10.0, abs=1e-6)
    assert parsed.pa_mpjpe_mm.to_numpy() == pytest.approx(0.0, abs=1e-6)
    assert m["Parsed_mpjpe_mm"] == pytest.approx(10.0, abs=1e-6) and "full_pa_mpjpe_mm" in m
    md = art.path("table.md").read_text()
    assert "full_network worse than PIOM" not in md and "no_pgca worse than PIOM" in md
    for line in ("| Parsed Trajectory | 10.00 |", "| No PGCA |", "| PIOM without the physics step |", "| PIOM |",
                 "| Goal (issue 15) |",
                 "| Variant (every sequence) | MPJPE | Wrist position |", "(the 2 not reversed)",
                 "| 025_mug top_pinch seed 0 |"):  # fmt: skip
        assert line in md, line
    assert "seed 2" not in md
