"""Stage 9: the trained policies on a UR5e with the hand on its flange, the sim twin or the real
robot, every command through the safety layer (RolloutLog)."""

from __future__ import annotations

from pathlib import Path

from artifacts_schema import ArtifactRef
from artifacts_schema.rollout import write_rollout_mcap
from gen2real.config.schema import ControlConfig, RetargetConfig, RolloutConfig, SceneConfig
from tasks.common import load_grasp_task, policy_folders
from tasks.runtime import Runtime
from tasks.stage import current_run, stage_task
from tasks.ui import artifact_key, publish_table

#: the stage's hand-kept version (its record and algorithm)
ROLLOUT_STAGE_VERSION = "1"


def _floating(store, evaluation: ArtifactRef | None) -> dict | None:
    """evaluate's floating-wrist summary of the same policies, when the flow made one."""
    if evaluation is None:
        return None
    from artifacts_schema.evaluation import read_eval_info

    return read_eval_info(Path(store.get(evaluation.id).path("rollouts.mcap")))["summary"]


@stage_task("rollout", ROLLOUT_STAGE_VERSION)
def rollout_task(
    object_id: str,
    demo_source: str,
    robot_trajectory: ArtifactRef,
    scene: ArtifactRef,
    config: RolloutConfig,
    control: ControlConfig,
    retarget: RetargetConfig,
    scene_config: SceneConfig,
    seed: int,
    runtime: Runtime,
    residual_policy: ArtifactRef | None = None,
    absolute_policy: ArtifactRef | None = None,
    evaluation: ArtifactRef | None = None,
    strategy: dict | None = None,
) -> ArtifactRef:
    """Each variant in ``config.variants`` over ``config.trials`` randomized twin trials (a dry run
    on hardware included), or, with ``config.execute``, one trial on the real robot."""
    from gen2real.rollout.plots import tracking_figure
    from gen2real.rollout.run import rollout_object

    run = current_run()
    # the anchor the policy was trained on (its grasp search saw the instruction's part)
    gtask, _ = load_grasp_task(run.store, demo_source, robot_trajectory, scene, retarget.robot, control, scene_config,
                               strategy)  # fmt: skip
    policies = policy_folders(run.store, "rollout", config.variants,
                              {"residual": residual_policy, "absolute": absolute_policy}, gtask.closure)  # fmt: skip
    progress = run.progress(description=f"rollout of {object_id} ({config.backend})")
    result = rollout_object(gtask, control, config, policies, seed, progress=progress.update)
    floating = _floating(run.store, evaluation)
    summary = result.summary
    info = {"object_id": object_id, **result.info, "criteria": control.success.model_dump(),
            "floating_summary": floating}  # fmt: skip
    metrics = {"backend": config.backend, "executed": result.info["executed"], "object_source": config.object_source,
               **{f"{v}.{k}": val for v, s in summary.items() for k, val in s.items() if not isinstance(val, dict)},
               **{f"floating.{v}.success_rate": s["success_rate"] for v, s in (floating or {}).items() if v in summary},
               **{f"timing.{k}": v for k, v in result.info["timing"].items()}}  # fmt: skip
    with run.draft(
        "RolloutLog", backend=config.backend, metrics=metrics, provenance={"demo_source": demo_source}
    ) as draft:
        result.trials.to_parquet(draft.path("trials.parquet"), index=False)
        write_rollout_mcap(draft.path("rollout.mcap"), info, result.recorded, draft.provenance_fields(), draft.config,
                           K=result.K, T_world_camera=result.T_world_camera)  # fmt: skip
        if result.recorded:
            tracking_figure(draft.path("tracking.png"), result.recorded[0],
                            f"{object_id}: {result.recorded[0]['mode']} on the UR5e {config.backend}")  # fmt: skip
        _success_figure(draft.path("success.png"), summary, floating, object_id, config)
        line = " · ".join(f"{v}: {s['success_rate']:.1%}" + (f" (floating {floating[v]['success_rate']:.1%})"
                                                               if floating and v in floating else "")
                          for v, s in summary.items())  # fmt: skip
        stored = run.put(draft, f"{config.backend}: {line}")
    publish_table(artifact_key("rollout", object_id, "success-rates"), result.rows(floating),
                  f"rollout success per variant for {object_id} ({config.backend}) beside evaluate's "
                  "floating wrist")  # fmt: skip
    progress.update(100.0)
    return stored.ref


def _success_figure(path, summary, floating, object_id, config) -> None:
    from gen2real.control.plots import success_figure

    bars = {}
    for v, s in summary.items():
        bars[f"{v} (UR5e {config.backend})"] = s
        if floating and v in floating:
            bars[f"{v} (floating wrist)"] = floating[v]
    success_figure(
        path, bars, f"{object_id}: {config.trials} trials per variant on the arm vs evaluate's floating wrist"
    )
