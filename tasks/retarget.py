"""Stage 6 task: retarget the human hand trajectory to the robot hand (RobotTrajectory)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from prefect import task

from artifacts_schema import ArtifactRef, GroundTruthRecord, HandTrack, SceneRecord, current_version
from artifacts_schema.perception import InteractionTrajectoryRecord
from artifacts_schema.robot import WRIST, RobotTrajectoryRecord, link_frame
from gen2real import __version__
from gen2real.config.schema import RetargetConfig, SceneConfig
from gen2real.errors import MissingResourceError
from gen2real.objects import ObjectCatalog
from gen2real.retarget import RETARGET_STAGE_VERSION
from gen2real.retarget.pipeline import retarget_hand
from gen2real.robot.config import RobotConfig
from gen2real.store import ArtifactDraft
from tasks.caching import StageCachePolicy
from tasks.runtime import Runtime
from tasks.ui import publish

#: demo_source → which GroundTruth hand track it reads
GROUND_TRUTH_TRACKS = {"ground_truth": "hand_rendered", "ground_truth_clean": "hand_clean"}


@dataclass(frozen=True)
class _Timing:
    times: np.ndarray
    fps: float


def _human_track(store, demo_source: str, source: ArtifactRef):
    """The human hand trajectory (its timing, the hand, the object poses that go with it):
    the parsed InteractionTrajectory, or one of the GroundTruth tracks (evaluation modes)."""
    if demo_source == "parsed":
        it = InteractionTrajectoryRecord.read_mcap(store.get(source.id).path("interaction.mcap"))
        h = it.hand
        return _Timing(it.times, it.fps), HandTrack(h.global_orient, h.transl, h.pose, h.keypoints), it.T_world_object
    if demo_source not in GROUND_TRUTH_TRACKS:
        raise MissingResourceError(
            f"demo_source={demo_source!r} is not known (parsed | {' | '.join(GROUND_TRUTH_TRACKS)})"
        )
    gt = GroundTruthRecord.read_mcap(store.get(source.id).path("ground_truth.mcap"))
    track = getattr(gt, GROUND_TRUTH_TRACKS[demo_source])
    T_obj = gt.T_world_object_rendered if demo_source == "ground_truth" else gt.T_world_object_clean
    return gt, track, T_obj


@task(
    name="retarget",
    cache_policy=StageCachePolicy(stage="retarget", version=RETARGET_STAGE_VERSION),
    persist_result=True,
)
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
    t0 = time.perf_counter()
    store = runtime.store()
    robot = RobotConfig.load(config.robot)
    if robot.digest() != robot_digest:
        raise RuntimeError(f"robot {robot.name} changed on disk while the flow ran; rerun it")
    gt, track, T_obj = _human_track(store, demo_source, source)
    kin = robot.build()
    out = retarget_hand(track.global_orient, track.transl, track.pose, track.keypoints, robot, config, kin=kin,
                        wrist_frame=WRIST, link_frame=link_frame)  # fmt: skip
    t_solve = time.perf_counter() - t0
    times = np.asarray(gt.times, dtype=np.float64)
    record = RobotTrajectoryRecord(
        object_id=object_id, robot=robot.name, demo_source=demo_source, source_id=source.id, method=config.method,
        fps=gt.fps, joint_names=tuple(robot.joints), actuator_names=tuple(robot.actuators),
        actuated_joints=tuple(robot.actuated), tip_names=out.tip_names,
        human_keypoints=tuple(robot.fingertips[t] for t in out.tip_names), scale=out.scale, times=times,
        T_world_wrist=out.T_world_wrist, joints=out.joints, actuators=out.actuators, tips=out.tips,
        tip_targets=out.tip_targets, tip_error=out.tip_error, frames_tf=out.frames_tf, T_parent_link=out.T_parent_link,
    )  # fmt: skip
    metrics = {"demo_source": demo_source, "robot": robot.name, **out.metrics}
    with ArtifactDraft(
        type="RobotTrajectory",
        schema_version=current_version("RobotTrajectory"),
        stage="retarget",
        stage_version=RETARGET_STAGE_VERSION,
        backend=config.method,
        config=config.model_dump(mode="json"),
        parents={"source": source.id, "scene": scene.id},
        seed=None,
        metrics=metrics,
        provenance={
            "gen2real": __version__,
            "object_id": object_id,
            "demo_source": demo_source,
            "robot": robot.name,
            "robot_digest": robot_digest,
        },
    ) as draft:
        record.write_mcap(draft.path("robot_trajectory.mcap"), draft.provenance_fields(), draft.config)
        if config.render_frames > 0:
            _figure(draft.path("retarget.png"), store, scene, scene_config, robot, record, T_obj, config)
        draft.timings.update(solve=t_solve, total=time.perf_counter() - t0)
        stored = store.put(draft)
    publish(
        "retarget",
        object_id,
        stored,
        f"{config.method} to {robot.name} from `{demo_source}`: mean fingertip error "
        f"{metrics['tip_error_mm_mean']:.1f} mm (p95 {metrics['tip_error_mm_p95']:.1f} mm), "
        f"joint limits exceeded by {metrics['joint_limit_violation_rad_max']:.1e} rad at most",
    )
    return stored.ref


def _figure(path, store, scene, scene_config, robot, record, T_obj, config) -> None:
    from gen2real.retarget.plot import retarget_figure
    from gen2real.robot.render import render_robot_over_object

    sc = SceneRecord.read_mcap(store.get(scene.id).path("scene.mcap"))
    mesh = ObjectCatalog().get(record.object_id).load_mesh()
    T = len(record.times)
    frames = sorted({round(x) for x in np.linspace(0, T - 1, config.render_frames + 2)[1:-1]} or {0})
    poses = [(T_obj[f], record.T_world_wrist[f], dict(zip(record.joint_names, record.joints[f], strict=True)))
             for f in frames]  # fmt: skip
    if robot.model_path.suffix.lower() == ".urdf":  # no floating wrist to pose: the plot alone
        renders, frames = np.zeros((0, 1, 1, 3), np.uint8), []
    else:
        renders = render_robot_over_object(robot.model_path, (mesh.vertices, mesh.faces), scene_config,
                                           sc.T_world_camera, poses)  # fmt: skip
    per_tip = np.linalg.norm(record.tips - record.tip_targets, axis=-1)
    retarget_figure(path, record.times, per_tip, record.tip_names, renders, frames,
                    f"{record.object_id}: {record.method} → {record.robot} ({record.demo_source})")  # fmt: skip
