"""The held-out sweep (``gen2real sweep OBJECT... | --objects non-paper-10``): one per-object flow
run per object (every stage cached: a rerun recomputes only what changed), and a table of success
per object and variant, the failing stage or criterion of each failure, and the wall time
(:mod:`gen2real.ops.sweep`). The report (markdown, parquet, a plot) goes under
``GEN2REAL_HOME/sweeps/<date>-<run>/``, and to the Prefect UI as a markdown and a table artifact.

A failed run is a row of its own and does not stop the others. With ``work_pool``, the objects run
as ``gen2real-object`` deployment runs on that pool, all at once (flows/object_runs.py).
"""

from __future__ import annotations

import time
from datetime import UTC, datetime
from typing import Any

from prefect import flow
from prefect.runtime import flow_run

from flows import object_runs


def _causes(store, summary: dict[str, Any] | None, thresholds: dict[str, float]) -> dict:
    """:func:`gen2real.ops.sweep.failure_causes` of a run's evaluation (empty without one)."""
    import pandas as pd

    from gen2real.ops.sweep import failure_causes

    ev = next((r for r in (summary or {}).get("stages", []) if r["name"] == "evaluate" and r.get("artifact_id")), None)
    if ev is None:
        return {}
    try:
        trials = pd.read_parquet(store.get(ev["artifact_id"]).path("trials.parquet"))
    except Exception:  # a report that cannot be read leaves the causes empty, not the sweep
        return {}
    return failure_causes(trials, thresholds)


@flow(name="gen2real-sweep", log_prints=True, validate_parameters=True)
def sweep_flow(
    objects: list[str],
    instruction: str | None = None,
    profile: str = "default",
    overrides: list[str] | None = None,
    seed: int = 0,
    work_pool: str | None = None,
    until: str | None = "evaluate",
    instructions: list[str | None] | None = None,
    asked_parts: list[str | None] | None = None,
) -> dict[str, Any]:
    """Every object's run with the same instruction, profile and overrides, and the sweep's table.

    Args:
        objects: YCB ids (one may come twice, with two instructions).
        instruction: the grasp instruction of every run (default: each object's default strategy).
        instructions: one instruction per object instead (a suite: ``gen2real sweep --suite``).
        asked_parts: the part each of ``instructions`` asks for: the row says whether the run's
            strategy grasps it (``as_asked``).
        profile, overrides, seed: of every run.
        work_pool: run the objects as deployment runs on this work pool (default: here, in turn).
        until: each run's last stage (default ``evaluate``, whose success the table reports; None:
            the whole flow, the sim twin's rollout included).
    """
    from gen2real.config import load_config
    from gen2real.home import Home
    from gen2real.ops import sweep as ops
    from gen2real.store import ArtifactStore
    from tasks.ui import Progress, artifact_key, publish_table

    overrides = list(overrides or [])
    cfg = load_config(profile, overrides)
    home = Home.from_env().ensure()
    store = ArtifactStore(home.store_url(cfg.store.root), cache_dir=home.root / "cache")
    started = datetime.now(UTC)
    per_run = list(instructions) if instructions is not None else [instruction] * len(objects)
    asked = list(asked_parts) if asked_parts is not None else [None] * len(objects)
    if len(per_run) != len(objects) or len(asked) != len(objects):
        raise ValueError(f"{len(objects)} objects, {len(per_run)} instructions and {len(asked)} asked parts")
    jobs = [
        {
            "object_id": o,
            "instruction": per_run[k],
            "asked_part": asked[k],
            "profile": profile,
            "seed": seed,
            "overrides": overrides,
            "until": until,
        }
        for k, o in enumerate(objects)
    ]
    progress = Progress(artifact_key("sweep", "progress"), f"sweep: {len(jobs)} object runs")
    t0 = time.perf_counter()
    print(
        f"sweep of {len(jobs)} runs, profile {profile}, instruction "
        + ("one per run" if instructions is not None else repr(instruction))
        + (f", on work pool {work_pool}" if work_pool else ", in this process")
    )

    thresholds = cfg.control.success.model_dump()
    run_id = str(flow_run.get_id() or f"local-{started.timestamp():.0f}")
    out = home.root / "sweeps" / f"{started.strftime('%Y%m%d-%H%M%S')}-{run_id[:8]}"
    out.mkdir(parents=True, exist_ok=True)
    head = (
        f"# Sweep {started.isoformat(timespec='seconds')}\n\nprofile `{profile}`, instruction "
        f"{'one per run' if instructions is not None else repr(instruction)}, overrides {overrides or 'none'}\n\n"
    )

    def row(job, outcome):
        s, e = outcome
        metrics = object_runs.report_metrics(store, s)
        return ops.sweep_row(job["object_id"], job["instruction"], profile, s, e, metrics,
                             _causes(store, s, thresholds), asked_part=job["asked_part"])  # fmt: skip

    finished: list[dict[str, Any]] = []

    def done(i, total, job, outcome):
        progress.update(95.0 * i / total)
        print(f"[{i}/{total}] {job['object_id']}: {outcome[1] or 'done'}")
        if i < total:  # the table so far: a sweep stopped early still leaves the rows it finished
            finished.append(row(job, outcome))
            (out / "report.md").write_text(
                head + f"{i} of {total} objects done, the sweep still running\n\n" + ops.markdown_table(finished)
            )

    outcomes = object_runs.run_objects(jobs, work_pool, "sweep", done)
    rows = [row(j, o) for j, o in zip(jobs, outcomes, strict=True)]
    import pandas as pd

    pd.DataFrame(rows).to_parquet(out / "rows.parquet", index=False)
    table = ops.markdown_table(rows)
    plot = ops.plot_success(rows, out / "success.png")
    report = head + f"{table}\n![success]({plot.name})\n"
    (out / "report.md").write_text(report)
    _publish(report, rows, publish_table)
    progress.update(100.0)
    residual = [float(r.get("success.residual") or 0.0) for r in rows]
    return {
        "report": str(out / "report.md"),
        "rows": str(out / "rows.parquet"),
        "objects": list(objects),
        "failed": [r["object"] for r in rows if r["state"] == "failed"],
        "mean_residual_success": round(sum(residual) / len(residual), 4) if residual else None,
        "seconds": round(time.perf_counter() - t0, 1),
    }


def _publish(report: str, rows: list[dict[str, Any]], publish_table) -> None:
    from prefect.artifacts import create_markdown_artifact

    from tasks.ui import _in_run

    if _in_run():
        create_markdown_artifact(key="sweep-report", markdown=report, description="the held-out sweep")
    keep = (
        "object",
        "instruction",
        "asked_part",
        "as_asked",
        "strategy",
        "state",
        "failed_stage",
        "success.residual",
        "success.replay",
        "failed_by.residual",
        "contact_on_part.residual",
        "contact_on_part.replay",
        "seconds",
    )
    publish_table("sweep-table", [{k: r.get(k) for k in keep} for r in rows], "the sweep's rows")
