"""PIOM's flows: its datasets, its training and its evaluation (the paper's Table III).

* :func:`piom_dataset_flow` (``gen2real piom dataset KIND``): one sequence per (object, strategy,
  seed) of the split's objects, fanned out over worker processes, each a flow run of its own whose
  tasks are cached (a rerun, or a run after a kill, redoes only the sequences not stored yet):

  - ``pretrain``: the train objects' collision → scene → the demonstrator's clean plan (PIOMSequence);
  - ``finetune``: the train objects through the real stages, video → depth → parse → align (and
    the PerceptionReport), supervised by their GroundTruth;
  - ``test``: the held-out objects the same way (Table III's sequences).

  Then one PIOMDataset of them (object assets; the finetune set's measured perturbation sizes).
* :func:`piom_train_flow` (``gen2real piom train``): the datasets, then PIOMWeights of a variant.
* :func:`piom_evaluate_flow` (``gen2real piom evaluate``): the test set, PIOM and its three
  ablations trained, then the PIOMReport (Table III).
"""

from __future__ import annotations

import time
from typing import Any

from prefect import flow

from gen2real.errors import ConfigError, Gen2RealError

#: dataset kind → (the split's objects, the seeds config, the first seed, where the sequence flow stops)
KINDS = {
    "pretrain": ("train_objects", "pretrain_seeds", 1000, "scene"),
    "finetune": ("train_objects", "finetune_seeds", 2000, "perception_quality"),
    "test": ("test_objects", "test_seeds", 0, "perception_quality"),
}


def instruction_for(object_id: str, strategy) -> str:
    """An instruction that selects ``strategy`` on ``object_id`` (its first cue that does).

    Raises:
        ConfigError: none of its cues selects it alone.
    """
    from gen2real.demo.language import StrategyBook, StrategyError
    from gen2real.objects import ObjectCatalog

    book = StrategyBook()
    name = ObjectCatalog().get(object_id).name
    for cue in (*strategy.cues, strategy.name.replace("_", " ")):
        text = f"grasp it, {cue}"
        try:
            if book.choose(object_id, text, name).name == strategy.name:
                return text
        except StrategyError:
            continue
    raise ConfigError(f"no instruction selects strategy {strategy.name} of {object_id}: give it a cue of its own")


def jobs(kind: str, cfg) -> list[dict[str, Any]]:
    """The sequences of dataset ``kind``: one dict (object, strategy, instruction, seed) each."""
    from gen2real.demo.language import StrategyBook
    from gen2real.objects import ObjectCatalog

    if kind not in KINDS:
        raise ConfigError(f"PIOM dataset kind must be one of {', '.join(KINDS)}, got {kind!r}")
    objects_key, seeds_key, first, _ = KINDS[kind]
    data = cfg.piom.data
    catalog = ObjectCatalog()
    leaked = sorted(set(catalog.paper_objects) & set(data.train_objects))
    if leaked:
        raise ConfigError(f"piom.data.train_objects holds paper objects {leaked}: they are held out for testing")
    held = sorted(set(catalog.paper_objects) - set(data.test_objects))
    if held:
        raise ConfigError(f"piom.data.test_objects must hold every paper object; missing {held}")
    out = []
    book = StrategyBook()
    objects = list(getattr(data, objects_key))
    limit = data.max_test_objects if kind == "test" else data.max_train_objects
    for oid in objects[:limit] if limit else objects:
        catalog.get(oid)  # an unknown id fails here, with the closest ids
        strategies = book.strategies(oid)
        for s in strategies[: data.max_strategies] if data.max_strategies else strategies:
            for k in range(getattr(data, seeds_key)):
                out.append(
                    {"object_id": oid, "strategy": s.name, "instruction": instruction_for(oid, s), "seed": first + k}
                )
    return out


@flow(name="gen2real-piom-sequence", log_prints=True)
def piom_sequence_flow(kind: str, job: dict[str, Any], profile: str, overrides: list[str]) -> dict[str, Any]:
    """One dataset sequence: the per-object stages up to ``scene`` (pretrain, then the clean plan)
    or to ``perception_quality`` (finetune / test). Returns its entry (artifact ids)."""
    from flows.per_object import walk
    from flows.validate import validate_run
    from gen2real.home import Home
    from tasks import Runtime, bind
    from tasks.piom_clean import piom_clean_task
    from tasks.runtime import result_storage

    until = KINDS[kind][3]
    summary = walk(job["object_id"], job["instruction"], profile, job["seed"], overrides, until)
    made = {r["name"]: r for r in summary["stages"]}
    entry = {
        "object_id": job["object_id"],
        "strategy": job["strategy"],
        "seed": job["seed"],
        "collision": made["collision"]["artifact_id"],
    }
    if kind == "pretrain":
        plan = validate_run(job["object_id"], job["instruction"], profile, job["seed"], overrides, until)
        runtime = Runtime.create(Home.from_env(), plan.cfg.store.root)
        task = bind(piom_clean_task, runtime, result_storage(runtime))
        scene = runtime.store().get(made["scene"]["artifact_id"]).ref
        ref = task(
            object_id=job["object_id"],
            strategy=plan.strategy.as_dict(),
            scene=scene,
            config=plan.cfg.video,
            seed=job["seed"],
            runtime=runtime,
        )
        return {**entry, "kind": "clean", "sequence": ref.id}
    return {
        **entry,
        "kind": "parsed",
        "interaction": made["align"]["artifact_id"],
        "ground_truth": made["video"]["artifacts"]["ground_truth"],
        "report": made.get("perception_quality", {}).get("artifact_id"),
    }


def _sequence_job(job: dict[str, Any]) -> dict[str, Any]:
    return piom_sequence_flow(job["kind"], job["job"], job["profile"], job["overrides"])


def run_sequences(kind: str, todo: list[dict[str, Any]], profile: str, overrides: list[str], workers: int,
                  on_done=None, fanout=None) -> tuple[list[dict], list[dict]]:  # fmt: skip
    """Every sequence of ``todo`` as its own flow run, in ``workers`` processes of ``fanout``'s
    runner (a Dask cluster by default, each sequence a task run); ``(entries, skipped)``."""
    from flows.fanout import run_jobs

    jobs = [{"kind": kind, "job": j, "profile": profile, "overrides": overrides} for j in todo]
    done = run_jobs(_sequence_job, jobs, workers,
                    None if on_done is None else (lambda d, n, j, e: on_done(d, n, j["job"], e)), fanout)  # fmt: skip
    entries = [r for _, r, e in done if e is None]
    skipped = [{**j["job"], "error": e} for j, _, e in done if e is not None]
    return entries, skipped


@flow(name="gen2real-piom-dataset", log_prints=True, validate_parameters=True)
def piom_dataset_flow(
    kind: str, profile: str = "default", overrides: list[str] | None = None, workers: int | None = None
) -> dict[str, Any]:
    """Build PIOM dataset ``kind`` (pretrain | finetune | test); returns its summary (dataset id)."""
    from gen2real.config import load_config
    from gen2real.home import Home
    from tasks import Runtime, bind
    from tasks.piom_data import piom_dataset_task
    from tasks.runtime import result_storage
    from tasks.ui import Progress, artifact_key

    overrides = list(overrides or [])
    cfg = load_config(profile, overrides)
    todo = jobs(kind, cfg)
    n_workers = min(workers or cfg.piom.data.workers, max(len(todo), 1))
    progress = Progress(artifact_key("piom", kind, "dataset", "progress"), f"PIOM {kind} dataset: sequences")
    t0 = time.perf_counter()

    def on_done(done, total, job, error):
        progress.update(95.0 * done / max(total, 1))
        state = f"skipped ({error})" if error else "done"
        print(f"[{done}/{total}] {job['object_id']} {job['strategy']} seed {job['seed']}: {state}")

    entries, skipped = run_sequences(kind, todo, profile, overrides, n_workers, on_done, cfg.fanout)
    seq_seconds = time.perf_counter() - t0
    if not entries:
        raise Gen2RealError(
            f"PIOM {kind} dataset: every sequence failed; first: {skipped[0]['error'] if skipped else '-'}"
        )
    runtime = Runtime.create(Home.from_env(), cfg.store.root)
    task = bind(piom_dataset_task, runtime, result_storage(runtime))
    collision = {e["object_id"]: e["collision"] for e in entries}
    split = {
        "train_objects": list(cfg.piom.data.train_objects),
        "test_objects": list(cfg.piom.data.test_objects),
        "profile": profile,
    }
    keep = [{k: v for k, v in e.items() if k != "collision"} for e in entries]
    ref = task(
        kind=kind, entries=keep, collision=collision, split=split, config=cfg.piom.for_training(), runtime=runtime
    )
    progress.update(100.0)
    return {
        "kind": kind,
        "dataset": ref.id,
        "pairs": len(entries),
        "skipped": skipped,
        "workers": n_workers,
        "sequence_seconds": round(seq_seconds, 1),
        "seconds": round(time.perf_counter() - t0, 1),
    }


def stored_dataset(store, artifact_id: str, kind: str) -> dict[str, Any]:
    """The summary of a PIOMDataset of ``kind`` already in ``store`` (an id or a unique prefix),
    in the form :func:`piom_dataset_flow` returns.

    Raises:
        ConfigError: it is no PIOMDataset, or one of another kind.
    """
    from gen2real.errors import MissingResourceError

    try:
        full = store.resolve(artifact_id)
    except (KeyError, MissingResourceError) as exc:
        raise ConfigError(f"--{kind} {artifact_id}: no such artifact in the store ({exc})") from None
    manifest = store.manifest(full)
    if manifest.type != "PIOMDataset" or manifest.backend != kind:
        raise ConfigError(
            f"--{kind} {artifact_id}: artifact {full[:12]} is a {manifest.type} ({manifest.backend}), not a {kind} "
            "PIOMDataset"
        )
    return {"kind": kind, "dataset": full, "pairs": manifest.metrics.get("pairs"), "stored": True}


@flow(name="gen2real-piom-train", log_prints=True, validate_parameters=True)
def piom_train_flow(
    profile: str = "default",
    overrides: list[str] | None = None,
    variant: str = "full",
    workers: int | None = None,
    pretrain: str | None = None,
    finetune: str | None = None,
) -> dict[str, Any]:
    """The pretraining and fine-tuning datasets, then PIOM (``variant``) trained on them.
    ``pretrain`` / ``finetune``: a stored PIOMDataset's id to train on instead of building one."""
    from gen2real.config import load_config
    from gen2real.home import Home
    from tasks import Runtime, bind
    from tasks.piom_data import VARIANTS, piom_train_task
    from tasks.runtime import result_storage

    if variant not in VARIANTS:
        raise ConfigError(f"PIOM variant must be one of {', '.join(VARIANTS)}, got {variant!r}")
    overrides = list(overrides or [])
    cfg = load_config(profile, overrides)
    t0 = time.perf_counter()
    runtime = Runtime.create(Home.from_env(), cfg.store.root)
    store = runtime.store()
    if pretrain:
        pre = stored_dataset(store, pretrain, "pretrain")
    else:
        pre = piom_dataset_flow("pretrain", profile, overrides, workers)
    if finetune:
        fine = stored_dataset(store, finetune, "finetune")
    elif cfg.piom.data.finetune_seeds:
        fine = piom_dataset_flow("finetune", profile, overrides, workers)
    else:
        fine = None
    data_seconds = time.perf_counter() - t0
    task = bind(piom_train_task, runtime, result_storage(runtime))
    t1 = time.perf_counter()
    ref = task(
        pretrain=store.get(pre["dataset"]).ref,
        finetune=store.get(fine["dataset"]).ref if fine else None,
        variant=variant,
        config=cfg.piom.for_training(),
        runtime=runtime,
    )
    return {
        "variant": variant,
        "weights": ref.id,
        "pretrain": pre,
        "finetune": fine,
        "dataset_seconds": round(data_seconds, 1),
        "train_seconds": round(time.perf_counter() - t1, 1),
    }


def check_variants(weights: dict[str, str]) -> dict[str, str]:
    """``weights`` when every key is a Table III variant.

    Raises:
        ConfigError: naming the unknown variant."""
    from tasks.piom_data import VARIANTS

    for v in weights:
        if v not in VARIANTS:
            raise ConfigError(f"--weights {v}=...: the variant must be one of {', '.join(VARIANTS)}")
    return weights


def stored_weights(runtime, store, setting: str) -> str:
    """The PIOMWeights artifact id of checkpoint ``setting`` (``shipped``, an id or prefix, a .pt path):
    a file is imported into the store first (keyed by its content).

    Raises:
        MissingResourceError: nothing there; CheckpointError: not a PIOM checkpoint of this build."""
    import re

    from gen2real.piom.weights import resolve_weights
    from gen2real.store.store import sha256_file
    from tasks import bind
    from tasks.piom_weights import piom_import_task
    from tasks.runtime import result_storage

    path, label = resolve_weights(setting, store)
    if re.fullmatch(r"[0-9a-f]{64}", label):  # already a stored PIOMWeights
        return label
    task = bind(piom_import_task, runtime, result_storage(runtime))
    return task(path=str(path), sha256=sha256_file(path), label=label, runtime=runtime).id


@flow(name="gen2real-piom-evaluate", log_prints=True, validate_parameters=True)
def piom_evaluate_flow(
    profile: str = "default",
    overrides: list[str] | None = None,
    variants: tuple[str, ...] = ("full", "no_perturbation", "no_cross_attention", "no_pgca"),
    workers: int | None = None,
    test: str | None = None,
    pretrain: str | None = None,
    finetune: str | None = None,
    weights: dict[str, str] | None = None,
) -> dict[str, Any]:
    """Table III: the held-out test set, PIOM and its ablations, the PIOMReport. ``test`` /
    ``pretrain`` / ``finetune``: stored PIOMDatasets to use instead of building them; ``weights``:
    variant → checkpoint (``shipped``, a PIOMWeights id, a .pt path) to score instead of training it."""
    from gen2real.config import load_config
    from gen2real.home import Home
    from tasks import Runtime, bind
    from tasks.piom_report import piom_report_task
    from tasks.runtime import result_storage

    overrides = list(overrides or [])
    cfg = load_config(profile, overrides)
    runtime = Runtime.create(Home.from_env(), cfg.store.root)
    store = runtime.store()
    given = {v: stored_weights(runtime, store, setting) for v, setting in check_variants(weights or {}).items()}
    test_set = stored_dataset(store, test, "test") if test else piom_dataset_flow("test", profile, overrides, workers)
    trained = {
        v: piom_train_flow(profile, overrides, v, workers, pretrain, finetune)["weights"]
        for v in variants
        if v not in given
    }
    weights = {**trained, **given}
    task = bind(piom_report_task, runtime, result_storage(runtime))
    ref = task(test=store.get(test_set["dataset"]).ref, weights=weights, config=cfg.piom, runtime=runtime)
    return {"report": ref.id, "test": test_set, "weights": weights}
