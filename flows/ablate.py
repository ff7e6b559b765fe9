"""The paper's Table II (``gen2real ablate``): success rates of the full pipeline and its ablations
on the paper's six objects, from the parsed video, once with the anchor's lift test off (the
paper's pipeline has none: ``control.anchor.search_candidates=0``) and once with this project's
default. Every row is per-object flows whose stages are cached: rows that share stages share them
(No Residual is the full run's absolute policy), and a rerun recomputes nothing.

=================  =========================================  =================
row                the per-object flow's overrides            variant scored
=================  =========================================  =================
full               (none: piom.backend=model)                 residual
No PIOM            piom.backend=off                           residual
No PIOM (+Offset)  piom.backend=offset                        residual
No Residual        (the full run)                             absolute
No Retargeting     retarget.method=copy                       residual
=================  =========================================  =================

A run whose rows score only the residual policy evaluates the residual and the replayed anchor
and trains no absolute policy (``evaluate.variants=[residual, replay]``): the absolute policy is
only No Residual's, from the full run.
"""

from __future__ import annotations

import time
from typing import Any

from prefect import flow

#: row → (its runs' extra overrides, the evaluated variant scored, the paper's name)
ROWS = {
    "full": ((), "residual", "Gen2Real (full)"),
    "no_piom": (("piom.backend=off",), "residual", "No PIOM"),
    "no_piom_offset": (("piom.backend=offset",), "residual", "No PIOM (+Offset)"),
    "no_residual": ((), "absolute", "No Residual"),
    "no_retargeting": (("retarget.method=copy",), "residual", "No Retargeting"),
}
#: setting → its overrides
SETTINGS = {"lift_test_off": ("control.anchor.search_candidates=0",), "default": ()}


def _run_job(job: dict[str, Any]) -> dict[str, Any]:
    from flows.per_object import object_flow

    summary = object_flow(object_id=job["object_id"], profile=job["profile"], seed=job["seed"],
                          overrides=list(job["overrides"]))  # fmt: skip
    report = next(r for r in summary["stages"] if r["name"] == "evaluate")
    return {"evaluate": report["artifact_id"], "seconds": summary["seconds"]}


def check_settings(settings: list[str] | None) -> None:
    """Raises ValueError naming any of ``settings`` that is not one of :data:`SETTINGS`."""
    unknown = sorted(set(settings or ()) - SETTINGS.keys())
    if unknown:
        raise ValueError(f"unknown Table II setting(s) {unknown}; the settings are {sorted(SETTINGS)}")


def ablation_runs(
    objects: list[str], profile: str, overrides: list[str], seed: int, settings: list[str] | None = None
) -> list[dict[str, Any]]:
    """One per-object run per (object, distinct override set, setting); ``settings``: some of
    :data:`SETTINGS` only (default all).

    Raises:
        ValueError: a setting that is not one of :data:`SETTINGS`.
    """
    check_settings(settings)
    runs = []
    for setting, s_over in SETTINGS.items():
        if settings and setting not in settings:
            continue
        seen = set()
        for r_over, _, _ in ROWS.values():
            if r_over in seen:
                continue
            seen.add(r_over)
            extra = _variants_override(r_over, overrides)
            for oid in objects:
                runs.append({"object_id": oid, "profile": profile, "seed": seed, "setting": setting,
                             "row_overrides": list(r_over),
                             "overrides": [*overrides, *s_over, *r_over, *extra]})  # fmt: skip
    return runs


def _variants_override(row_overrides: tuple[str, ...], overrides: list[str]) -> list[str]:
    """A run whose rows score no absolute policy does not train one (``evaluate.variants`` without
    it: 9 of a run's 15 minutes), unless the user set the variants; the full run keeps the default."""
    scored = {variant for r_over, variant, _ in ROWS.values() if r_over == row_overrides}
    if "absolute" in scored or any(o.split("=", 1)[0].strip() == "evaluate.variants" for o in overrides):
        return []
    variants = [v for v in ("residual", "replay") if v in scored or v == "replay"]  # replay: a cheap reference
    return [f"evaluate.variants=[{', '.join(variants)}]"]


@flow(name="gen2real-ablate", log_prints=True, validate_parameters=True)
def ablate_flow(profile: str = "default", overrides: list[str] | None = None, objects: list[str] | None = None,
                seed: int = 0, workers: int = 1, settings: list[str] | None = None) -> dict[str, Any]:  # fmt: skip
    """Table II: every row on every object in both settings (or in ``settings`` only); an
    AblationReport artifact."""
    from flows.fanout import run_jobs
    from gen2real.config import load_config
    from gen2real.home import Home
    from gen2real.objects import ObjectCatalog
    from tasks import Runtime, bind
    from tasks.piom_report import ablation_report_task
    from tasks.runtime import result_storage
    from tasks.ui import Progress, artifact_key

    overrides = list(overrides or [])
    cfg = load_config(profile, overrides)
    objects = list(objects or ObjectCatalog().paper_objects)
    runs = ablation_runs(objects, profile, overrides, seed, settings)
    progress = Progress(artifact_key("ablate", "table-ii", "progress"), "Table II: per-object runs")
    t0 = time.perf_counter()

    def on_done(done, total, job, error):
        progress.update(95.0 * done / total)
        print(f"[{done}/{total}] {job['object_id']} {job['setting']} {job['row_overrides']}: {error or 'done'}")

    done = run_jobs(_run_job, runs, workers, on_done, cfg.fanout)
    results = [{**{k: j[k] for k in ("object_id", "setting", "row_overrides")}, **(r or {}), "error": e}
               for j, r, e in done]  # fmt: skip
    runtime = Runtime.create(Home.from_env(), cfg.store.root)
    task = bind(ablation_report_task, runtime, result_storage(runtime))
    ref = task(results=results, rows={k: [list(v[0]), v[1], v[2]] for k, v in ROWS.items()}, runtime=runtime)
    progress.update(100.0)
    return {"report": ref.id, "runs": len(runs), "failed": [r for r in results if r["error"]],
            "seconds": round(time.perf_counter() - t0, 1)}  # fmt: skip
