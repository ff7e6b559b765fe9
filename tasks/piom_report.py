"""PIOM's evaluation tables (run by ``flows/piom.py`` and ``flows/ablate.py``): Table III
(PIOMReport) and Table II (AblationReport). Their own module, so their code is in no key but
theirs (a change to a table does not retrain the weights it reads)."""

from __future__ import annotations

import json
import time

from artifacts_schema import ArtifactRef, GroundTruthRecord
from artifacts_schema.perception import InteractionTrajectoryRecord
from artifacts_schema.piom import PIOMDatasetRecord
from gen2real.config.schema import PIOMConfig
from gen2real.objects import ObjectCatalog
from gen2real.piom import PIOM_STAGE_VERSION
from tasks.runtime import Runtime
from tasks.stage import current_run, stage_task

#: Table III's extra row: the full model's output before the physics step (``piom.physics``)
NETWORK_ALONE = "full_network"


@stage_task("piom_report", PIOM_STAGE_VERSION)
def piom_report_task(test: ArtifactRef, weights: dict[str, str], config: PIOMConfig, runtime: Runtime) -> ArtifactRef:
    """Table III (PIOMReport): on the held-out pairs of ``test``, the parsed trajectory and PIOM's
    refinement by each of ``weights`` (variant → PIOMWeights id) scored against the GroundTruth's
    clean trajectories (mm), per object and on average; markdown, parquet and a Prefect table."""
    import numpy as np
    import pandas as pd

    from gen2real.hand import HandModel
    from gen2real.objects.sdf import GridSDF
    from gen2real.perception.object_track import sample_model
    from gen2real.piom.data import ObjectAsset
    from gen2real.piom.error_parts import ERROR_PART_COLUMNS, error_parts_table, hand_error_parts
    from gen2real.piom.metrics import TABLE_III_COLUMNS, physical_metrics, table_iii_goals, trajectory_errors
    from gen2real.piom.physics import physics_step
    from gen2real.piom.refine import RefineError, refine_with_model
    from gen2real.piom.train import load_checkpoint
    from tasks.ui import publish_table

    run = current_run()
    store = run.store
    ds = store.read(test, PIOMDatasetRecord)
    models = {v: load_checkpoint(store.local_path(wid, "piom.pt")) for v, wid in weights.items()}
    hand_model = HandModel(n_points=config.model.hand_points)
    progress = run.progress("table-iii", description="PIOM Table III")
    rows, skipped = [], []
    for i, e in enumerate(ds.entries):
        it = store.read(e["interaction"], InteractionTrajectoryRecord)
        gt = store.read(e["ground_truth"], GroundTruthRecord)
        o = ds.objects[e["object_id"]]
        sdf = GridSDF.from_grid(o["sdf"], o["sdf_lo"], o["sdf_hi"])
        mesh = ObjectCatalog().get(e["object_id"]).load_mesh()
        model_points = sample_model(mesh.vertices, mesh.faces, 2000, 0)[0]
        parsed = (it.hand.trajectory(), it.object.trajectory())
        candidates = {"Parsed": parsed}
        try:
            for v, m in models.items():
                asset = ObjectAsset(e["object_id"], o["points"], o["centres"], sdf)
                t0 = time.perf_counter()
                h, ob = refine_with_model(*parsed, m, asset)
                if v == "full" and config.physics.active:  # what the physics step adds
                    candidates[NETWORK_ALONE] = (h, ob)
                candidates[v] = (physics_step(h, ob, sdf, hand_model, config.physics, parsed=parsed)[0], ob)
                candidates[v + ":seconds"] = time.perf_counter() - t0
        except RefineError as exc:  # every row scores the same sequences: this one is left out of all
            skipped.append({"object_id": e["object_id"], "strategy": e["strategy"], "seed": e["seed"],
                            "error": str(exc)})  # fmt: skip
            continue
        for name, value in candidates.items():
            if name.endswith(":seconds"):
                continue
            h, ob = value
            row = {
                "variant": name,
                "object_id": e["object_id"],
                "strategy": e["strategy"],
                "seed": e["seed"],
                **trajectory_errors(h, ob, gt.hand_clean, gt.object_clean, model_points),
                **physical_metrics(h, ob, sdf, hand_model, gt.hand_clean, gt.object_clean),
                **hand_error_parts(h.keypoints, gt.hand_clean.keypoints),
            }
            row["seconds"] = candidates.get(name + ":seconds")
            rows.append(row)
        progress.update(100.0 * (i + 1) / len(ds.entries))
    frame = pd.DataFrame(rows)
    cols = [k for k, _ in TABLE_III_COLUMNS]
    order = ["Parsed", *[v for v in ("no_perturbation", "no_cross_attention", "no_pgca", NETWORK_ALONE, "full")
                         if v in models or (v == NETWORK_ALONE and v in set(frame.variant))]]  # fmt: skip
    mean = frame.groupby("variant")[cols].mean().reindex(order)
    names = {
        "Parsed": "Parsed Trajectory",
        "no_perturbation": "No Perturbation Pretraining",
        "no_cross_attention": "No Cross-Attention",
        "no_pgca": "No PGCA",
        NETWORK_ALONE: "PIOM without the physics step",
        "full": "PIOM",
    }
    header = "| Variant | " + " | ".join(t for _, t in TABLE_III_COLUMNS) + " |"
    lines = [header, "|" + "---|" * (len(TABLE_III_COLUMNS) + 1)]
    for v, r in mean.iterrows():
        lines.append(
            f"| {names.get(v, v)} | " + " | ".join("—" if not np.isfinite(x) else f"{x:.2f}" for x in r) + " |"
        )
    goals = table_iii_goals(mean)
    if goals:
        lines += ["", "| Goal (issue 15) | Figure | Met |", "|---|---|---|"]
        lines += [f"| {g['goal']} | {g['figure']} | {'yes' if g['met'] else 'no'} |" for g in goals]
    # where the hand's error lives: the wrist's position, its rotation, or the fingers
    lines += ["", error_parts_table(frame, order, names)]
    # per sequence: where the mean comes from (a reversed parse, ~180 degrees of wrist error, is
    # a stage-3 failure PIOM is not expected to mend)
    lines += ["", "| Sequence | Parsed wrist rotation error (deg) | "
              + " | ".join(f"MPJPE {names.get(v, v)}" for v in order) + " |",
              "|" + "---|" * (len(order) + 2)]  # fmt: skip
    per = frame.pivot_table(index=["object_id", "strategy", "seed"], columns="variant", values="mpjpe_mm", sort=False)
    wrist = frame[frame.variant == "Parsed"].set_index(["object_id", "strategy", "seed"])["wrist_rotation_deg"]
    for key, r in per.iterrows():
        lines.append(f"| {key[0]} {key[1]} seed {key[2]} | {wrist.get(key, float('nan')):.0f} | "
                     + " | ".join(f"{r.get(v, float('nan')):.2f}" for v in order) + " |")  # fmt: skip
    md = "\n".join(lines)
    metrics = {f"{v}_{k}": (None if not np.isfinite(x) else float(x)) for v, r in mean.iterrows() for k, x in r.items()}
    part_cols = [k for k, _ in ERROR_PART_COLUMNS if k != "mpjpe_mm"]  # MPJPE is in the main table's means
    parts = frame.groupby("variant")[part_cols]
    metrics.update({f"{v}_{k}": float(x) for v, r in parts.mean().iterrows() for k, x in r.items() if np.isfinite(x)})
    metrics.update(sequences=len(ds.entries) - len(skipped), skipped=len(skipped),
                   goals_met=sum(g["met"] for g in goals), goals=len(goals))  # fmt: skip
    with run.draft(
        "PIOMReport",
        backend="ground-truth",
        metrics=metrics,
        parents={"test": test.id, **{f"weights_{v}": w for v, w in weights.items()}},
    ) as draft:
        draft.path("table.md").write_text(
            md + "\n\nAll errors in mm against the GroundTruth's clean trajectories, "
            "over every frame of each held-out sequence, mean over sequences.\n"
        )
        frame.to_parquet(draft.path("table.parquet"))
        draft.path("table.json").write_text(mean.reset_index().to_json(orient="records", indent=1))
        draft.path("skipped.json").write_text(json.dumps(skipped, indent=1))
        stored = run.put(draft, md, subject="table-iii")
    publish_table("piom-table-iii", mean.reset_index().round(2).to_dict(orient="records"), "PIOM Table III (mm)")
    progress.update(100.0)
    return stored.ref


@stage_task("ablate", PIOM_STAGE_VERSION)
def ablation_report_task(results: list[dict], rows: dict[str, list], runtime: Runtime) -> ArtifactRef:
    """Table II (AblationReport) from the per-object runs' EvalReports: each row's success rate per
    object and setting, and the mean over objects; markdown, parquet and a Prefect table."""
    import pandas as pd

    from tasks.ui import publish_table

    run = current_run()
    store = run.store
    records = []
    for row, (overrides, variant, title) in rows.items():
        for r in results:
            if list(r["row_overrides"]) != list(overrides):
                continue
            rate = None
            if r.get("evaluate"):
                rate = store.manifest(r["evaluate"]).metrics.get(f"{variant}.success_rate")
            records.append(
                {
                    "row": row,
                    "title": title,
                    "object_id": r["object_id"],
                    "setting": r["setting"],
                    "variant": variant,
                    "success_rate": rate,
                    "evaluate": r.get("evaluate"),
                    "error": r.get("error"),
                }
            )
    frame = pd.DataFrame(records)
    # every row, in Table II's order, "—" where its runs failed (a pivot would drop an all-empty row)
    settings = list(dict.fromkeys(r["setting"] for r in results))
    table = frame.pivot_table(
        index="title", columns="setting", values="success_rate", aggfunc="mean", dropna=False
    ).reindex(index=[title for _, _, title in rows.values()], columns=settings)
    lines = [
        "| Model variant | " + " | ".join(f"SR ({c})" for c in table.columns) + " |",
        "|---|" + "---|" * len(table.columns),
    ]
    for title, r in table.iterrows():
        lines.append(f"| {title} | " + " | ".join("—" if pd.isna(x) else f"{100 * x:.1f}%" for x in r) + " |")
    md = "\n".join(lines)
    metrics = {
        f"{row}.{setting}": (None if pd.isna(x) else float(x))
        for (row, setting), x in frame.groupby(["row", "setting"]).success_rate.mean().items()
    }
    parents = {
        f"{r['object_id']}:{r['setting']}:{'+'.join(r['row_overrides']) or 'full'}": r["evaluate"]
        for r in results
        if r.get("evaluate")
    }
    with run.draft("AblationReport", backend="mujoco", metrics=metrics, parents=parents) as draft:
        draft.path("table.md").write_text(md + "\n\nMean success rate over the objects; per object in table.parquet.\n")
        frame.to_parquet(draft.path("table.parquet"))
        draft.path("table.json").write_text(frame.to_json(orient="records", indent=1))
        stored = run.put(draft, md, subject="table-ii")
    publish_table("ablate-table-ii", table.reset_index().to_dict(orient="records"), "Table II: success rates")
    return stored.ref
