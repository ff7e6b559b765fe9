"""Stage 8: randomized trials of each trained variant under the paper's success criteria
(EvalReport)."""

from __future__ import annotations

from prefect import task
from prefect.cache_policies import NO_CACHE

from artifacts_schema import ArtifactRef
from artifacts_schema.evaluation import write_rollouts_mcap
from gen2real.config.schema import ControlConfig, EvaluateConfig, RetargetConfig, SceneConfig
from gen2real.control import CONTROL_STAGE_VERSION
from gen2real.control.plots import strength_figure, strength_rows, success_figure, success_rows
from tasks.common import load_grasp_task, policy_folders
from tasks.runtime import Runtime
from tasks.stage import current_run, stage_task
from tasks.ui import artifact_key, publish_table

#: the rule every trial is judged by, as the report states it
RULE = ("all four at every control step, world frame; object vs the object reference, joints and fingertips vs "
        "the anchor (after grasp closure, if on) posed kinematically")  # fmt: skip


@task(name="evaluate-trials", task_run_name="{variant} trials, chunk {chunk}", cache_policy=NO_CACHE,
      persist_result=False)  # fmt: skip
def trial_chunk_task(variant: str, chunk: int, job: tuple) -> list[dict]:
    """One chunk of a variant's trials (a job of ``trial_chunks``): its rows. The evaluation's key
    covers it: a chunk is never cached on its own."""
    from gen2real.control.evaluate import run_chunk

    return run_chunk(job)


def _chunk_mapper(runtime: Runtime, workers: int, progress):
    """``jobs → rows per job`` for ``evaluate_variants``: each chunk a task run on the runtime's
    Dask cluster (tasks/fanout.py); ``None`` (the process pool) where the runtime asks for the pool
    or there is only one worker."""
    if runtime.fanout.runner != "dask" or workers <= 1:
        return None
    from tasks.fanout import map_task

    def run(jobs: list[tuple]) -> list[list[dict]]:
        calls = [{"variant": j[2], "chunk": j[6], "job": j} for j in jobs]
        return map_task(trial_chunk_task, calls, runtime.fanout, workers,
                        lambda done, total, *_: progress.update(80.0 * done / total))  # fmt: skip

    return run


@stage_task("evaluate", CONTROL_STAGE_VERSION)
def evaluate_task(
    object_id: str,
    demo_source: str,
    robot_trajectory: ArtifactRef,
    scene: ArtifactRef,
    config: EvaluateConfig,
    control: ControlConfig,
    retarget: RetargetConfig,
    scene_config: SceneConfig,
    seed: int,
    runtime: Runtime,
    residual_policy: ArtifactRef | None = None,
    absolute_policy: ArtifactRef | None = None,
    strategy: dict | None = None,
) -> ArtifactRef:
    """N randomized trials of each variant in ``config.variants`` (the same trials for all), at each
    randomization strength of ``config.strengths``; with the run's ``strategy``, the share of the
    fingertips' contacts on its part (``contact_on_part``)."""
    from gen2real.control.evaluate import evaluate_variants, record_rollout

    run = current_run()
    # with the strategy every trial counts the fingertips' contacts on the part the instruction asked for
    gtask, _ = load_grasp_task(run.store, demo_source, robot_trajectory, scene, retarget.robot, control, scene_config,
                               strategy)  # fmt: skip
    policies = policy_folders(run.store, "evaluate", config.variants,
                              {"residual": residual_policy, "absolute": absolute_policy}, gtask.closure)  # fmt: skip
    progress = run.progress(description=f"evaluation of {object_id}")
    df, summary = evaluate_variants(gtask, control, config, policies, seed,
                                    map_chunks=_chunk_mapper(runtime, config.n_envs, progress))  # fmt: skip
    progress.update(80.0)
    rollouts = [record_rollout(gtask, control, v, f, seed + config.seed_offset + 7919 * (i + 1))
                for v, f in policies.items() for i in range(config.record_rollouts)]  # fmt: skip
    metrics = {"demo_source": demo_source, "action_space": control.action_space, "trials": config.trials,
               "anchor_closure": gtask.closure,
               **{f"{v}.{k}": val for v, s in summary.items() for k, val in s.items()}}  # fmt: skip
    info = {"object_id": object_id, "demo_source": demo_source, "robot": gtask.robot.name,
            "action_space": control.action_space, "criteria": {**control.success.model_dump(), "rule": RULE},
            "summary": summary, "anchor_closure": gtask.closure}  # fmt: skip
    with run.draft("EvalReport", backend="mujoco", metrics=metrics, provenance={"demo_source": demo_source}) as draft:
        df.to_parquet(draft.path("trials.parquet"), index=False)
        write_rollouts_mcap(draft.path("rollouts.mcap"), info, rollouts, draft.provenance_fields(), draft.config)
        success_figure(draft.path("success.png"), summary,
                       f"{object_id}: {config.trials} trials per variant ({control.action_space})")  # fmt: skip
        strength_figure(draft.path("strengths.png"), summary, config.strengths, f"{object_id}: success vs strength")
        stored = run.put(draft, " · ".join(f"{v}: {s['success_rate']:.1%}" for v, s in summary.items()))
    publish_table(artifact_key("evaluate", object_id, "success-rates"), success_rows(summary),
                  f"success per variant for {object_id}")  # fmt: skip
    publish_table(artifact_key("evaluate", object_id, "strengths"), strength_rows(summary, config.strengths),
                  f"success per variant and randomization strength for {object_id}")  # fmt: skip
    progress.update(100.0)
    return stored.ref
