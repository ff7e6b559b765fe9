"""The nightly evaluation (``gen2real-nightly``; ``gen2real nightly`` runs it now): one per-object
flow run per configured object at the checkout's commit, a row each in the trend table, a markdown
report with plots, a Prefect table artifact, and the regressions against the last night flagged in
the report, sent to ``nightly.webhook_url`` and failing the run's state.

A failure in one object's run does not stop the others: it is a row of its own (``state:
failed``, its failing stage and error). With ``nightly.work_pool`` set, the objects run as
``gen2real-object`` deployment runs on that pool (``gen2real deploy`` registers it there,
``gen2real worker`` starts its workers), all at once: as many run side by side as there are
workers; without it, they run one after another inside this flow run. Either way every stage is
cached: a night whose code and config did not change reruns nothing and checks the cache.
The bookkeeping (rows, regressions, plots, markdown) is :mod:`gen2real.ops.nightly`.
"""

from __future__ import annotations

import json
import subprocess
import time
import urllib.error
import urllib.request
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from prefect import flow
from prefect.runtime import flow_run

from flows import object_runs
from gen2real.errors import Gen2RealError

ROOT = Path(__file__).resolve().parents[1]


class NightlyRegressionError(Gen2RealError):
    """The night regressed against the last one (its report lists how)."""


def checkout_commit(root: Path = ROOT) -> str:
    """The checkout's commit (``-dirty`` when it has uncommitted changes), or ``unknown``."""
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10, check=True).stdout.strip()  # fmt: skip
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("-dirty" if dirty else "")


def post_webhook(url: str, doc: dict[str, Any], timeout: float = 10.0) -> str:
    """POST ``doc`` as JSON to ``url``; a line saying how it went (a failure does not raise)."""
    req = urllib.request.Request(url, data=json.dumps(doc, default=str).encode(), method="POST",
                                 headers={"Content-Type": "application/json"})  # fmt: skip
    try:
        with urllib.request.urlopen(req, timeout=timeout) as reply:
            return f"sent: HTTP {reply.status}"
    except (urllib.error.URLError, OSError) as exc:
        return f"not sent: {type(exc).__name__}: {exc}"


@flow(name="gen2real-nightly", log_prints=True, validate_parameters=True)
def nightly_flow(objects: list[str] | None = None, profile: str | None = None,
                 overrides: list[str] | None = None) -> dict[str, Any]:  # fmt: skip
    """Every configured object's run, its row in the trend table, the report and the regressions.

    Args:
        objects: the objects (default ``nightly.objects``, else the paper's six).
        profile: the profile of every object's run (default ``nightly.profile``).
        overrides: config overrides of the nightly's settings and of every object's run.
    """
    from gen2real.config import load_config
    from gen2real.home import Home
    from gen2real.objects import ObjectCatalog
    from gen2real.ops import nightly as ops
    from gen2real.store import ArtifactStore
    from tasks.ui import Progress, artifact_key, publish_table

    overrides = list(overrides or [])
    settings = load_config(profile or "default", overrides).nightly
    profile = profile or settings.profile
    run_overrides = [*settings.overrides, *overrides]
    cfg = load_config(profile, run_overrides)
    objects = list(objects or settings.objects or ObjectCatalog().paper_objects)
    home = Home.from_env().ensure()
    store = ArtifactStore(home.store_url(cfg.store.root), cache_dir=home.root / "cache")
    started = datetime.now(UTC)
    night = {"night": str(flow_run.get_id() or f"local-{started.timestamp():.0f}"),
             "date": started.isoformat(timespec="microseconds"), "commit": checkout_commit()}  # fmt: skip
    digest = ops.config_digest(cfg)
    jobs = [{"object_id": o, "profile": profile, "seed": 0, "overrides": run_overrides} for o in objects]
    progress = Progress(artifact_key("nightly", "progress"), f"nightly: {len(jobs)} object runs")
    t0 = time.perf_counter()
    print(f"nightly {night['date']} at {night['commit'][:12]}: {len(jobs)} objects, profile {profile}, "
          + (f"on work pool {settings.work_pool}" if settings.work_pool else "in this process"))  # fmt: skip

    def done(i, total, job, outcome):
        progress.update(90.0 * i / total)
        print(f"[{i}/{total}] {job['object_id']}: {outcome[1] or 'done'}")

    outcomes = object_runs.run_objects(jobs, settings.work_pool, "nightly", done)
    rows = [ops.trend_row(night, j["object_id"], profile, digest, s, e, object_runs.report_metrics(store, s))
            for j, (s, e) in zip(jobs, outcomes, strict=True)]  # fmt: skip
    folder = home.root / "nightly"
    table = ops.append_trend(folder / "trend.parquet", rows)
    found = ops.regressions(table, night["night"], settings.success_drop_points, settings.wall_time_factor,
                            settings.min_stage_seconds)  # fmt: skip
    out = folder / f"{started.strftime('%Y%m%d-%H%M%S')}-{night['night'][:8]}"
    out.mkdir(parents=True, exist_ok=True)
    plots = {"success per object over nights": ops.plot_success(table, out / "success.png"),
             "wall time per stage": ops.plot_wall_time(table, night["night"], out / "wall_time.png")}  # fmt: skip
    report = ops.markdown_report(table, night["night"], found, plots)
    (out / "report.md").write_text(report)
    _publish(report, rows, publish_table)
    doc: dict[str, Any] = {**night, "objects": objects, "report": str(out / "report.md"),
                           "trend": str(folder / "trend.parquet"), "regressions": [g.as_dict() for g in found],
                           "failed": [r["object"] for r in rows if r["state"] == "failed"],
                           "seconds": round(time.perf_counter() - t0, 1)}  # fmt: skip
    if found and settings.webhook_url:
        doc["webhook"] = post_webhook(settings.webhook_url, {
            "text": f"gen2real nightly {night['date']} at {night['commit'][:12]}: {len(found)} regression(s)\n"
                    + "\n".join(g.message for g in found),
            "night": night, "regressions": doc["regressions"], "report": doc["report"]})  # fmt: skip
        print(f"webhook {doc['webhook']}")
    progress.update(100.0)
    if found:
        raise NightlyRegressionError(f"{len(found)} regression(s) against the last night: "
                                     + "; ".join(g.message for g in found) + f" (report: {doc['report']})")  # fmt: skip
    return doc


def _publish(report: str, rows: list[dict[str, Any]], publish_table) -> None:
    from prefect.artifacts import create_markdown_artifact

    from tasks.ui import _in_run

    if _in_run():
        create_markdown_artifact(key="nightly-report", markdown=report, description="the nightly evaluation")
    keep = ("object", "state", "failed_stage", "success.residual", "success.replay", "success.absolute", "mpjpe_mm",
            "add_s_mm", "retarget_tip_mm", "seconds", "commit")  # fmt: skip
    publish_table("nightly-trend", [{k: r.get(k) for k in keep} for r in rows], "tonight's rows of the trend table")
