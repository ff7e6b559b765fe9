"""The per-object flow: image + instruction → ... → evaluation, by walking the stage graph
(:mod:`flows.stages`).

Each stage is a cached task; the flow only wires artifact references between them and records,
per stage, its final state (``Completed``, ``Cached``, ``Failed`` or, after Ctrl-C,
``Interrupted``), artifact ids and wall seconds. A failed stage ends the run: the stages after it do not start.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

from prefect import flow
from prefect.runtime import flow_run
from prefect.states import State

from flows.lifetime import RunInterrupted, sigint_since
from flows.stages import STAGES, Stage
from flows.validate import validate_run
from gen2real.home import Home
from tasks import Runtime, bind
from tasks.runtime import result_storage


class StageFailedError(RuntimeError):
    """A stage failed; ``summary`` holds the rows of the stages that ran."""

    def __init__(self, message: str, summary: dict[str, Any]):
        super().__init__(message)
        self.summary = summary


def interrupting(err: BaseException | None) -> BaseException | None:
    """The Ctrl-C (KeyboardInterrupt) or termination signal (Prefect's ``TerminationSignal``, what
    SIGTERM raises during a flow run) in ``err``'s chain of causes, if any. A stage's clean-up can
    fail after the signal and replace it: on SIGTERM to the run's process group, PPO's worker
    processes die with the CLI, and closing their pipes in the stage's ``finally`` raised
    ``EOFError`` over the ``TerminationSignal``. As a stage failure, that let ``gen2real ablate``
    go on to its next run instead of ending."""
    from prefect.exceptions import TerminationSignal

    seen: set[int] = set()
    while err is not None and id(err) not in seen:
        if isinstance(err, (KeyboardInterrupt, TerminationSignal)):
            return err
        seen.add(id(err))
        err = err.__cause__ or err.__context__
    return None


def _run_stage(stage: Stage, task, kwargs: Mapping[str, Any]) -> tuple[dict[str, Any], Any]:
    """Run one bound stage task; its summary row and its result (None when it failed).

    Raises:
        KeyboardInterrupt, TerminationSignal: the stage failed because the run was interrupted
            (:func:`interrupting`, or a SIGINT came during the stage:
            :func:`flows.lifetime.sigint_since`); the run ends instead of recording a failed stage.
    """
    t0, since = time.perf_counter(), time.monotonic()
    state: State = task(**kwargs, return_state=True)
    row: dict[str, Any] = {"name": stage.name, "state": state.name, "artifact_id": None,
                           "seconds": round(time.perf_counter() - t0, 3)}  # fmt: skip
    if state.is_failed() or state.is_crashed() or state.is_cancelled():
        err = state.result(raise_on_failure=False)
        signal = interrupting(err) if isinstance(err, BaseException) else None
        if signal is None and sigint_since(since):  # a library swallowed the KeyboardInterrupt
            signal = KeyboardInterrupt(f"Ctrl-C during stage {stage.name} ({type(err).__name__} raised under it)")
        if signal is not None:
            raise signal
        row["state"] = "Failed"
        row["error"] = f"{type(err).__name__}: {err}" if isinstance(err, BaseException) else str(err)
        return row, None
    ref = state.result()
    if isinstance(ref, dict):  # a stage writing several artifacts: the first is its main one
        row["artifact_id"] = next(iter(ref.values())).id
        row["artifacts"] = {role: r.id for role, r in ref.items()}
    else:
        row["artifact_id"] = ref.id
    if row["state"] not in ("Completed", "Cached"):
        row["state"] = "Completed"
    return row, ref


def walk(
    object_id: str,
    instruction: str | None = None,
    profile: str = "default",
    seed: int = 0,
    overrides: list[str] | None = None,
    until: str | None = None,
    graph: tuple[Stage, ...] = STAGES,
) -> dict[str, Any]:
    """Validate the run, then run ``graph``'s planned stages in order inside the current flow run;
    returns the run summary (see :func:`object_flow`).

    Raises:
        StageFailedError: a stage failed (the summary holds the rows of the stages that ran).
    """
    t0 = time.perf_counter()
    plan = validate_run(object_id, instruction, profile, seed, overrides or [], until, graph)
    runtime = Runtime.create(Home.from_env(), plan.cfg.store.root, plan.cfg.fanout)
    storage = result_storage(runtime)
    rows: list[dict[str, Any]] = []
    summary: dict[str, Any] = {
        "flow_run_id": str(flow_run.get_id()),
        "object": object_id,
        "instruction": instruction,
        "strategy": plan.strategy_summary,
        "profile": profile,
        "seed": seed,
        "demo_source": plan.cfg.demo_source,
        "store": runtime.store_url,
        "stages": rows,
    }
    made: dict[str, Any] = {}
    for stage in plan.stages:
        started = time.perf_counter()
        try:
            kwargs = stage.kwargs(plan.cfg, plan.values, made)
            row, result = _run_stage(stage, bind(stage.load(), runtime, storage), {**kwargs, "runtime": runtime})
        except KeyboardInterrupt as exc:  # Ctrl-C: the stage's row says Interrupted, the run ends (flows/lifetime.py)
            raise RunInterrupted.during(stage.name, started, summary, t0) from exc
        rows.append(row)
        if result is None:
            break
        made[stage.name] = result
    summary["seconds"] = round(time.perf_counter() - t0, 3)
    failed = [r for r in rows if r["state"] == "Failed"]
    if failed:
        raise StageFailedError(f"stage {failed[0]['name']} failed: {failed[0].get('error')}", summary)
    return summary


@flow(name="gen2real-object", log_prints=True, validate_parameters=True, persist_result=True)
def object_flow(
    object_id: str,
    instruction: str | None = None,
    profile: str = "default",
    seed: int = 0,
    overrides: list[str] | None = None,
    until: str | None = None,
) -> dict[str, Any]:
    """Run every stage for one object; returns the run summary.

    Args:
        object_id: a YCB id (``gen2real objects`` lists them).
        instruction: the grasp instruction (used from the video stage on).
        profile: ``quick``, ``default`` or ``paper``.
        seed: the run's seed (scene placement, later the demonstrator and PPO).
        overrides: dotted-key config overrides, ``["scene.camera.width=640"]``.
        until: stop after this stage (e.g. ``perception_quality`` to look at the parse before training).
    """
    return walk(object_id, instruction, profile, seed, overrides, until)
