"""Stage 7: the grasping policy trained by PPO in MuJoCo (Policy)."""

from __future__ import annotations

from artifacts_schema import ArtifactRef
from gen2real.config.schema import ControlConfig, PolicyConfig, RetargetConfig, SceneConfig
from gen2real.control import CONTROL_STAGE_VERSION
from tasks.common import load_grasp_task
from tasks.runtime import Runtime
from tasks.stage import current_run, stage_task


@stage_task("policy", CONTROL_STAGE_VERSION)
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
    strategy: dict | None = None,
) -> ArtifactRef:
    """Train PPO (``config.mode``: residual on the anchor, or absolute) on the object's task; with
    the run's ``strategy`` the anchor's grasp search prefers contacts on its part."""
    from gen2real.control.train import train_policy

    run = current_run()
    gtask, _ = load_grasp_task(run.store, demo_source, robot_trajectory, scene, retarget.robot, control, scene_config,
                               strategy)  # fmt: skip
    progress = run.progress(config.mode, description=f"PPO ({config.mode}) on {object_id}")
    provenance = {"demo_source": demo_source, "mode": config.mode, "action_space": control.action_space}
    with run.draft("Policy", backend=f"sb3-ppo-{config.mode}", provenance=provenance) as draft:
        metrics = train_policy(gtask, control, config, seed, draft.folder, progress=progress.update)
        draft.metrics.update(demo_source=demo_source, mode=config.mode, action_space=control.action_space,
                             anchor_closure=gtask.closure, **metrics)  # fmt: skip
        draft.timings["train"] = metrics["wall_s"]
        stored = run.put(draft, f"PPO {config.mode} ({control.action_space}) from `{demo_source}`: "
                         f"{metrics['timesteps']} steps in {metrics['wall_s']:.0f} s, final training success "
                         f"{metrics['final_train_success']:.0%}", subject=f"{object_id}-{config.mode}")  # fmt: skip
    progress.update(100.0)
    return stored.ref
