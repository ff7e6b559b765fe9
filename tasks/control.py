"""Stage 7 and 8 tasks: train the grasping policy (Policy) and evaluate it (EvalReport)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from prefect import task

from artifacts_schema import ArtifactRef, CollisionAssetRecord, RobotTrajectoryRecord, SceneRecord, current_version
from artifacts_schema.evaluation import write_rollouts_mcap
from gen2real import __version__
from gen2real.config.schema import ControlConfig, EvaluateConfig, PolicyConfig, RetargetConfig, SceneConfig
from gen2real.control import CONTROL_STAGE_VERSION, grasp_task
from gen2real.objects import ObjectCatalog
from gen2real.robot.config import RobotConfig
from gen2real.sim import ObjectBody
from gen2real.store import ArtifactDraft
from tasks.caching import StageCachePolicy
from tasks.retarget import _human_track
from tasks.runtime import Runtime
from tasks.ui import Progress, artifact_key, publish


def load_task(store, demo_source: str, robot_trajectory: ArtifactRef, scene: ArtifactRef, robot_name: str,
              control: ControlConfig, scene_config: SceneConfig):  # fmt: skip
    """The grasping task of one object: anchor, object reference, object and its rest pose."""
    rt = RobotTrajectoryRecord.read_mcap(store.get(robot_trajectory.id).path("robot_trajectory.mcap"))
    source = ArtifactRef(id=rt.source_id, type=store.manifest(rt.source_id).type, schema_version=1)
    _, _, T_obj_ref = _human_track(store, demo_source, source)
    sc = SceneRecord.read_mcap(store.get(scene.id).path("scene.mcap"))
    col = CollisionAssetRecord.read_mcap(store.get(sc.collision_asset_id).path("collision.mcap"))
    mesh = ObjectCatalog().get(rt.object_id).load_mesh()
    obj = ObjectBody((mesh.vertices, mesh.faces), col.parts, col.mass)
    robot = RobotConfig.load(robot_name)
    if demo_source == "parsed":  # the Scene's true pose is GroundTruth: place the object where perception found it
        from gen2real.scene.stage import settle_on_table

        T_rest = settle_on_table(obj, scene_config, T_obj_ref[0])
    else:
        T_rest = sc.T_world_object
    return grasp_task(robot, rt, T_obj_ref, obj, scene_config, T_rest, control), rt


@task(
    name="policy",
    cache_policy=StageCachePolicy(stage="policy", version=CONTROL_STAGE_VERSION),
    persist_result=True,
)
def policy_task(
    object_id: str,
    demo_source: str,
    robot_trajectory: ArtifactRef,
    scene: ArtifactRef,
    config: PolicyConfig,
    control: ControlConfig,
    retarget: RetargetConfig,
    scene_config: SceneConfig,
    seed: int,
    runtime: Runtime,
) -> ArtifactRef:
    """Train PPO (``config.mode``: residual on the anchor, or absolute) on the object's task."""
    t0 = time.perf_counter()
    store = runtime.store()
    gtask, _ = load_task(store, demo_source, robot_trajectory, scene, retarget.robot, control, scene_config)
    progress = Progress(artifact_key("policy", object_id, config.mode, "progress"),
                        f"PPO ({config.mode}) on {object_id}")  # fmt: skip
    from gen2real.control.train import train_policy

    with ArtifactDraft(
        type="Policy",
        schema_version=current_version("Policy"),
        stage="policy",
        stage_version=CONTROL_STAGE_VERSION,
        backend=f"sb3-ppo-{config.mode}",
        config={"policy": config.model_dump(mode="json"), "control": control.model_dump(mode="json")},
        parents={"robot_trajectory": robot_trajectory.id, "scene": scene.id},
        seed=seed,
        provenance={
            "gen2real": __version__,
            "object_id": object_id,
            "demo_source": demo_source,
            "mode": config.mode,
            "action_space": control.action_space,
        },
    ) as draft:
        metrics = train_policy(gtask, control, config, seed, draft.folder, progress=progress.update)
        draft.metrics.update(demo_source=demo_source, mode=config.mode, action_space=control.action_space,
                             anchor_closure=gtask.closure, **metrics)  # fmt: skip
        draft.timings.update(train=metrics["wall_s"], total=time.perf_counter() - t0)
        stored = store.put(draft)
    progress.update(100.0)
    publish("policy", f"{object_id}-{config.mode}", stored,
            f"PPO {config.mode} ({control.action_space}) from `{demo_source}`: {metrics['timesteps']} steps in "
            f"{metrics['wall_s']:.0f} s, final training success {metrics['final_train_success']:.0%}")  # fmt: skip
    return stored.ref


@task(
    name="evaluate",
    cache_policy=StageCachePolicy(stage="evaluate", version=CONTROL_STAGE_VERSION),
    persist_result=True,
)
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
) -> ArtifactRef:
    """N randomized trials of each variant in ``config.variants`` (the same trials for all)."""
    t0 = time.perf_counter()
    store = runtime.store()
    gtask, _ = load_task(store, demo_source, robot_trajectory, scene, retarget.robot, control, scene_config)
    refs = {"residual": residual_policy, "absolute": absolute_policy, "replay": None}
    policies: dict[str, Path | None] = {}
    for v in config.variants:
        if v != "replay" and refs[v] is None:
            raise ValueError(f"evaluate: variant {v} needs its trained policy")
        policies[v] = None if v == "replay" else Path(store.get(refs[v].id).path("policy.zip")).parent
    from gen2real.control.evaluate import evaluate_variants, record_rollout

    progress = Progress(artifact_key("evaluate", object_id, "progress"), f"evaluation of {object_id}")
    df, summary = evaluate_variants(gtask, control, config, policies, seed)
    progress.update(80.0)
    rollouts = [record_rollout(gtask, control, v, f, seed + config.seed_offset + 7919 * (i + 1))
                for v, f in policies.items() for i in range(config.record_rollouts)]  # fmt: skip
    parents = {"robot_trajectory": robot_trajectory.id, "scene": scene.id}
    parents.update({f"{v}_policy": refs[v].id for v in policies if refs.get(v) is not None})
    metrics = {"demo_source": demo_source, "action_space": control.action_space, "trials": config.trials,
               "anchor_closure": gtask.closure,
               **{f"{v}.{k}": val for v, s in summary.items() for k, val in s.items()}}  # fmt: skip
    criteria = {**control.success.model_dump(), "rule": "all four at every control step, world frame; "
                "object vs the object reference, joints and fingertips vs the anchor (after grasp closure, if on) "
                "posed kinematically"}  # fmt: skip
    with ArtifactDraft(
        type="EvalReport",
        schema_version=current_version("EvalReport"),
        stage="evaluate",
        stage_version=CONTROL_STAGE_VERSION,
        backend="mujoco",
        config={"evaluate": config.model_dump(mode="json"), "control": control.model_dump(mode="json")},
        parents=parents,
        seed=seed,
        metrics=metrics,
        provenance={"gen2real": __version__, "object_id": object_id, "demo_source": demo_source},
    ) as draft:
        df.to_parquet(draft.path("trials.parquet"), index=False)
        info = {"object_id": object_id, "demo_source": demo_source, "robot": gtask.robot.name,
                "action_space": control.action_space, "criteria": criteria, "summary": summary,
                "anchor_closure": gtask.closure}  # fmt: skip
        write_rollouts_mcap(draft.path("rollouts.mcap"), info, rollouts, draft.provenance_fields(), draft.config)
        _success_plot(draft.path("success.png"), summary, object_id, control)
        draft.timings["total"] = time.perf_counter() - t0
        stored = store.put(draft)
    _publish_table(object_id, summary)
    publish("evaluate", object_id, stored, " · ".join(f"{v}: {s['success_rate']:.1%}" for v, s in summary.items()))
    return stored.ref


def _success_plot(path, summary: dict, object_id: str, control: ControlConfig) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = ["success_rate", "pass_rotation", "pass_translation", "pass_joint_position", "pass_fingertip_position"]
    labels = ["success", "rotation < 30°", "translation < 3 cm", "joints < 8 cm", "fingertips < 6 cm"]
    fig, ax = plt.subplots(figsize=(9, 3.4), constrained_layout=True)
    width = 0.8 / max(len(summary), 1)
    for i, (v, s) in enumerate(summary.items()):
        x = np.arange(len(cols)) + i * width
        bars = ax.bar(x, [s[c] for c in cols], width, label=v)
        ax.bar_label(bars, fmt="%.2f", fontsize=7)
    ax.set_xticks(np.arange(len(cols)) + width * (len(summary) - 1) / 2, labels)
    ax.set_ylim(0, 1.1)
    ax.set_ylabel("fraction of trials")
    ax.set_title(f"{object_id}: {next(iter(summary.values()))['trials']} trials per variant ({control.action_space})")
    ax.legend()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _publish_table(object_id: str, summary: dict) -> None:
    from tasks.ui import _in_run

    if not _in_run():
        return
    from prefect.artifacts import create_table_artifact

    rows = [{"variant": v, **{k: s[k] for k in ("trials", "success_rate", "pass_rotation", "pass_translation",
                                                "pass_joint_position", "pass_fingertip_position")}}
            for v, s in summary.items()]  # fmt: skip
    create_table_artifact(key=artifact_key("evaluate", object_id, "success"), table=rows,
                          description=f"success per variant for {object_id}")  # fmt: skip
