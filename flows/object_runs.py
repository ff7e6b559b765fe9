"""Per-object flow runs on behalf of a flow that runs many (the nightly evaluation, the held-out
sweep): in this process one after another, or as ``gen2real-object`` deployment runs on a work
pool all at once (as many side by side as the pool has workers). A run that fails is an outcome
of its own (its summary so far and its error), never the end of the others.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

#: the per-object deployment's full name (flow name / deployment name)
OBJECT_DEPLOYMENT = "gen2real-object/gen2real-object"
#: the stages whose manifests' metrics a run's row reads
REPORT_STAGES = ("evaluate", "perception_quality", "retarget")
#: a job's keys that are the per-object flow's parameters
PARAMETERS = ("object_id", "instruction", "profile", "seed", "overrides", "until")

Outcome = tuple[dict[str, Any] | None, str | None]


def in_process(job: dict[str, Any]) -> Outcome:
    """One object's run as a subflow of the current flow run: (summary, error)."""
    from flows.per_object import StageFailedError, object_flow

    state = object_flow(**{k: job.get(k) for k in PARAMETERS}, return_state=True)
    result = state.result(raise_on_failure=False)
    if isinstance(result, StageFailedError):
        return result.summary, str(result)
    if isinstance(result, BaseException):
        return None, f"{type(result).__name__}: {result}"
    return result, None


def on_pool(job: dict[str, Any], label: str = "run") -> Outcome:
    """One object's run as a ``gen2real-object`` deployment run (a worker of the pool runs it)."""
    from prefect.deployments import run_deployment

    run = run_deployment(
        OBJECT_DEPLOYMENT,
        parameters={k: job.get(k) for k in PARAMETERS},
        timeout=None,
        poll_interval=2,
        flow_run_name=f"{label}-{job['object_id']}",
    )
    state = run.state
    if state is None or not state.is_completed():
        result = state.result(raise_on_failure=False) if state is not None else None
        summary = getattr(result, "summary", None)
        message = str(result) if isinstance(result, BaseException) else (state.message if state else "no state")
        return summary, f"flow run {run.name} ended {state.name if state else '?'}: {message}"
    return state.result(), None


def run_objects(
    jobs: list[dict[str, Any]],
    work_pool: str | None,
    label: str,
    on_done: Callable[[int, int, dict[str, Any], Outcome], None] | None = None,
) -> list[Outcome]:
    """Every job's outcome, in the order of ``jobs``: on ``work_pool`` all at once, else here one
    after another; ``on_done(done, total, job, outcome)`` after each (on a pool: once, at the end)."""
    outcomes: list[Outcome] = []
    if work_pool:
        with ThreadPoolExecutor(max_workers=max(1, len(jobs))) as pool:
            outcomes = list(pool.map(lambda j: on_pool(j, label), jobs))
        if on_done is not None:
            for i, (job, out) in enumerate(zip(jobs, outcomes, strict=True)):
                on_done(i + 1, len(jobs), job, out)
        return outcomes
    for job in jobs:
        outcomes.append(in_process(job))
        if on_done is not None:
            on_done(len(outcomes), len(jobs), job, outcomes[-1])
    return outcomes


def report_metrics(store, summary: dict[str, Any] | None) -> dict[str, dict[str, Any]]:
    """The manifests' metrics of a run's :data:`REPORT_STAGES` (a report that cannot be read
    leaves its stage's entry empty, not the row)."""
    out: dict[str, dict[str, Any]] = {}
    for r in (summary or {}).get("stages", []):
        if r["name"] in REPORT_STAGES and r.get("artifact_id"):
            try:
                out[r["name"]] = dict(store.get(r["artifact_id"]).manifest.metrics)
            except Exception:
                out[r["name"]] = {}
    return out
