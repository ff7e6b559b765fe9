"""PIOM's data and training tasks (run by ``flows/piom.py``): a dataset and trained weights (the
clean pretraining sequence is :mod:`tasks.piom_clean`'s, the evaluation tables
:mod:`tasks.piom_report`'s: each task module is its own key's code, so a change to a table does
not retrain). Each is cached like a stage: the key holds its code, config and inputs, so a rerun
recomputes only what changed."""

from __future__ import annotations

import json
import time
from typing import Any

from artifacts_schema import ArtifactRef, CollisionAssetRecord, GroundTruthRecord
from artifacts_schema.perception import InteractionTrajectoryRecord
from artifacts_schema.piom import PIOMDatasetRecord, PIOMSequenceRecord
from gen2real.objects import ObjectCatalog
from gen2real.piom import PIOM_STAGE_VERSION
from gen2real.piom.configuration import PIOMTrainingConfig
from tasks.runtime import Runtime
from tasks.stage import current_run, stage_task


@stage_task("piom_dataset", PIOM_STAGE_VERSION)
def piom_dataset_task(
    kind: str, entries: list[dict], collision: dict[str, str], split: dict, config: PIOMTrainingConfig, runtime: Runtime
) -> ArtifactRef:
    """The PIOMDataset of ``entries`` (artifact ids per pair): each object's points, centres and
    signed-distance grid (from its collision parts, ``collision`` {object: CollisionAsset id}), and
    for parsed pairs the perturbation sizes they show (what the parse gets wrong)."""
    from gen2real.objects.sdf import GridSDF
    from gen2real.piom.data import Poses, measure_perturbation, object_asset

    run = current_run()
    store = run.store
    progress = run.progress(kind, description=f"PIOM {kind} dataset: object assets")
    objects: dict[str, dict[str, Any]] = {}
    t0 = time.perf_counter()
    ids = sorted({e["object_id"] for e in entries})
    for i, oid in enumerate(ids):
        mesh = ObjectCatalog().get(oid).load_mesh()
        parts = store.read(collision[oid], CollisionAssetRecord).parts
        asset = object_asset(oid, mesh.vertices, mesh.faces, config.model.object_points, config.model.object_keypoints)
        values, lo, hi = GridSDF(parts, spacing=config.data.sdf_spacing_m).to_grid()
        objects[oid] = {"points": asset.points, "centres": asset.centres, "sdf": values, "sdf_lo": lo, "sdf_hi": hi}
        progress.update(80.0 * (i + 1) / len(ids))
    seconds = {"assets": time.perf_counter() - t0}
    perturbation: dict[str, Any] = {}
    pairs = []
    for e in entries:
        if e["kind"] == "parsed":
            it = store.read(e["interaction"], InteractionTrajectoryRecord)
            gt = store.read(e["ground_truth"], GroundTruthRecord)
            pairs.append(
                (Poses.from_trajectories(it.hand, it.object), Poses.from_trajectories(gt.hand_clean, gt.object_clean))
            )
    if pairs:
        measured, raw = measure_perturbation(pairs, config.perturb)
        perturbation = {"config": measured.model_dump(mode="json"), "measured": raw}
    parents = {
        f"{e['kind']}:{e['object_id']}:{e['strategy']}:{e['seed']}": e.get("sequence") or e["interaction"]
        for e in entries
    }
    record = PIOMDatasetRecord(kind, tuple(entries), split, perturbation, objects)
    metrics = {
        "pairs": len(entries),
        "objects": len(ids),
        **{f"perturb_{k}": v for k, v in perturbation.get("measured", {}).items()},
    }
    with run.draft("PIOMDataset", backend=kind, metrics=metrics, parents=parents) as draft:
        run.write(draft, record)
        draft.timings.update(seconds)
        stored = run.put(draft, f"{kind}: {len(entries)} pairs of {len(ids)} objects", subject=kind)
    progress.update(100.0)
    return stored.ref


def load_pairs(store, dataset: PIOMDatasetRecord):
    """``(pairs, assets)`` of a dataset: :class:`~gen2real.piom.data.Pair` per entry (clean: no
    source; parsed: the aligned trajectory as source, the GroundTruth as target with a symmetric
    object's pose the equivalent nearest the parsed one, :func:`~gen2real.piom.data.equivalent_target`)
    and :class:`ObjectAsset` per object."""
    from gen2real.objects.sdf import GridSDF
    from gen2real.piom.data import ObjectAsset, Pair, Poses, equivalent_target

    assets = {
        oid: ObjectAsset(oid, o["points"], o["centres"], GridSDF.from_grid(o["sdf"], o["sdf_lo"], o["sdf_hi"]))
        for oid, o in dataset.objects.items()
    }
    pairs = []
    for e in dataset.entries:
        name = f"{e['object_id']}/{e['strategy']}/{e['seed']}"
        if e["kind"] == "clean":
            seq = store.read(e["sequence"], PIOMSequenceRecord)
            pairs.append(Pair(e["object_id"], Poses.from_trajectories(seq.hand, seq.object), None, name))
        else:
            it = store.read(e["interaction"], InteractionTrajectoryRecord)
            gt = store.read(e["ground_truth"], GroundTruthRecord)
            source = Poses.from_trajectories(it.hand, it.object)
            # a symmetric object's true pose as the equivalent one nearest the parse's
            target, _ = equivalent_target(source, Poses.from_trajectories(gt.hand_clean, gt.object_clean),
                                          assets[e["object_id"]])  # fmt: skip
            pairs.append(Pair(e["object_id"], target, source, name))
    return pairs, assets


#: Table III's ablations: variant → (config update of piom.model, perturbation pretraining on)
VARIANTS = {
    "full": ({}, True),
    "no_perturbation": ({}, False),
    "no_cross_attention": ({"cross_attention": False}, True),
    "no_pgca": ({"pgca": False}, True),
}


def variant_config(config: PIOMTrainingConfig, variant: str) -> PIOMTrainingConfig:
    update, _ = VARIANTS[variant]
    return config.model_copy(update={"model": config.model.model_copy(update=update)})


@stage_task("piom_train", PIOM_STAGE_VERSION)
def piom_train_task(
    pretrain: ArtifactRef, finetune: ArtifactRef | None, variant: str, config: PIOMTrainingConfig, runtime: Runtime
) -> ArtifactRef:
    """Train PIOM (``variant``: full or a Table III ablation) on the datasets (PIOMWeights): the
    checkpoint, the loss curve (PNG and CSV), the measured perturbation used."""
    import torch

    from gen2real import threads
    from gen2real.piom.data import MEASURED_PERTURBATION, measure_perturbation, usable_pairs
    from gen2real.piom.train import save_checkpoint, train_piom

    run = current_run()
    store = run.store
    pre = store.read(pretrain, PIOMDatasetRecord)
    pre_pairs, assets = load_pairs(store, pre)
    fine_pairs, left_out = [], []
    perturb, measured_raw = config.perturb, {}
    if finetune is not None:
        fine = store.read(finetune, PIOMDatasetRecord)
        fine_pairs, fine_assets = load_pairs(store, fine)
        fine_pairs, left_out = usable_pairs(
            fine_pairs, config.data.max_wrist_error_deg, config.data.max_object_error_m, fine_assets
        )
        assets.update(fine_assets)
        if fine_pairs:
            # the sizes the pairs it fine-tunes on show, measured here (not read from the dataset's record,
            # which holds what the measurement of its day measured); the settings nothing measures stay the user's
            measured, measured_raw = measure_perturbation([(p.source, p.target) for p in fine_pairs], config.perturb)
            perturb = config.perturb.model_copy(update={k: getattr(measured, k) for k in MEASURED_PERTURBATION})
    cfg = variant_config(config, variant).model_copy(update={"perturb": perturb})
    _, perturbed = VARIANTS[variant]
    steps_per_epoch = -(-len(pre_pairs) // cfg.train.batch_size)
    total = cfg.train.pretrain_epochs * steps_per_epoch + cfg.train.finetune_epochs * -(
        -len(fine_pairs) // cfg.train.batch_size
    )
    progress = run.progress(variant, description=f"training PIOM ({variant})")
    done = {"n": 0}

    def on_step(phase, step, steps, terms):
        done["n"] += 1
        if done["n"] % 5 == 0 or done["n"] == total:
            progress.update(100.0 * done["n"] / max(total, 1))

    t0 = time.perf_counter()
    with threads.limited(cfg.train.threads or torch.get_num_threads()):
        model, log = train_piom(pre_pairs, fine_pairs, assets, cfg, on_step=on_step, perturbed=perturbed)
    seconds = time.perf_counter() - t0
    frame = log.frame()
    last = (
        {
            f"final_{k}": float(frame[frame.phase == frame.phase.iloc[-1]][k].iloc[-1])
            for k in ("total", "object_points", "hand_points", "joint_angles", "smooth", "penetration")
        }
        if len(frame)
        else {}
    )
    metrics = {
        "variant": variant,
        "pretrain_pairs": len(pre_pairs),
        "finetune_pairs": len(fine_pairs),
        "finetune_pairs_left_out": len(left_out),
        "steps": done["n"],
        "train_seconds": seconds,
        "parameters": sum(p.numel() for p in model.parameters()),
        **last,
    }
    meta = {
        "variant": variant,
        "datasets": {"pretrain": pretrain.id, "finetune": finetune.id if finetune else None},
        "finetune_left_out": left_out,
        "perturb": perturb.model_dump(mode="json"),
        "perturb_measured": measured_raw,
        "train": cfg.train.model_dump(mode="json"),
    }
    with run.draft("PIOMWeights", backend=variant, metrics=metrics, provenance={"variant": variant}) as draft:
        save_checkpoint(draft.path("piom.pt"), model, meta)
        frame.to_csv(draft.path("loss.csv"), index=False)
        loss_figure(draft.path("loss.png"), frame, f"PIOM ({variant})")
        draft.path("train.json").write_text(json.dumps(meta, indent=1, sort_keys=True))
        draft.timings["train"] = seconds
        stored = run.put(
            draft,
            f"{variant}: {done['n']} steps in {seconds / 60:.1f} min, final loss "
            f"{last.get('final_total', float('nan')):.4f} (`loss.png`)",
            subject=variant,
        )
    progress.update(100.0)
    return stored.ref


def loss_figure(path, frame, title: str) -> None:
    """Every loss term per epoch, pretraining then fine-tuning."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    x = range(len(frame))
    for k in ("total", "object_points", "hand_points"):
        ax[0].plot(x, frame[k], label=k)
    for k in ("joint_angles", "smooth", "penetration"):
        ax[1].plot(x, frame[k], label=k)
    for a in ax:
        a.set(xlabel="epoch (pretrain, then finetune)", yscale="log")
        a.legend(fontsize=8)
        if "finetune" in set(frame.phase):
            a.axvline(int((frame.phase == "pretrain").sum()) - 0.5, color="k", lw=0.8, ls=":")
    ax[0].set(title="total and point-cloud terms (m)")
    ax[1].set(title="joint angles (rad²), smoothness, penetration (m)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
