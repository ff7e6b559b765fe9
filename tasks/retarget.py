"""Stage 6: the human hand trajectory retargeted to the robot hand (RobotTrajectory)."""

from __future__ import annotations

import time

from artifacts_schema import ArtifactRef, SceneRecord
from artifacts_schema.robot import WRIST, RobotTrajectoryRecord, link_frame
from gen2real.config.schema import RetargetConfig, SceneConfig
from gen2real.objects import ObjectCatalog
from gen2real.retarget import RETARGET_STAGE_VERSION
from gen2real.retarget.pipeline import retarget_hand
from gen2real.retarget.plot import retarget_overview
from gen2real.robot.config import RobotConfig
from tasks.common import human_demo
from tasks.runtime import Runtime
from tasks.stage import current_run, stage_task


@stage_task("retarget", RETARGET_STAGE_VERSION)
def retarget_task(
    object_id: str,
    demo_source: str,
    source: ArtifactRef,
    scene: ArtifactRef,
    config: RetargetConfig,
    robot_digest: str,
    scene_config: SceneConfig,
    runtime: Runtime,
) -> ArtifactRef:
    """Retarget the human hand of ``source`` to ``config.robot`` by ``config.method``.

    ``demo_source`` says which human trajectory that is (``ground_truth``: the GroundTruth
    hand as rendered, an explicit evaluation mode); it is recorded in the manifest, its
    provenance and the MCAP. ``robot_digest`` (:meth:`RobotConfig.digest`) puts the robot's
    YAML and model file into the cache key. ``scene`` gives the camera for the renders.
    """
    run = current_run()
    robot = RobotConfig.load(config.robot)
    if robot.digest() != robot_digest:
        raise RuntimeError(f"robot {robot.name} changed on disk while the flow ran; rerun it")
    demo = human_demo(run.store, demo_source, source)
    t0 = time.perf_counter()
    out = retarget_hand(demo.hand, robot, config, kin=robot.build(), wrist_frame=WRIST, link_frame=link_frame)
    t_solve = time.perf_counter() - t0
    record = RobotTrajectoryRecord(
        object_id=object_id, robot=robot.name, demo_source=demo_source, source_id=source.id, method=config.method,
        fps=demo.hand.fps, joint_names=tuple(robot.joints), actuator_names=tuple(robot.actuators),
        actuated_joints=tuple(robot.actuated), tip_names=out.tip_names,
        human_keypoints=tuple(robot.fingertips[t] for t in out.tip_names), scale=out.scale, times=demo.hand.times,
        T_world_wrist=out.T_world_wrist, joints=out.joints, actuators=out.actuators, tips=out.tips,
        tip_targets=out.tip_targets, tip_error=out.tip_error, frames_tf=out.frames_tf, T_parent_link=out.T_parent_link,
    )  # fmt: skip
    metrics = {"demo_source": demo_source, "robot": robot.name, **out.metrics}
    provenance = {"demo_source": demo_source, "robot": robot.name, "robot_digest": robot_digest}
    with run.draft("RobotTrajectory", backend=config.method, metrics=metrics, provenance=provenance) as draft:
        run.write(draft, record)
        draft.timings["solve"] = t_solve
        if config.render_frames > 0:
            mesh = ObjectCatalog().get(object_id).load_mesh()
            retarget_overview(draft.path("retarget.png"), run.read(scene, SceneRecord).T_world_camera,
                              (mesh.vertices, mesh.faces), scene_config, robot, record, demo.object.T_object,
                              config.render_frames)  # fmt: skip
        stored = run.put(draft, f"{config.method} to {robot.name} from `{demo_source}`: mean fingertip error "
                         f"{metrics['tip_error_mm_mean']:.1f} mm (p95 {metrics['tip_error_mm_p95']:.1f} mm), "
                         f"joint limits exceeded by {metrics['joint_limit_violation_rad_max']:.1e} rad "
                         "at most")  # fmt: skip
    return stored.ref
