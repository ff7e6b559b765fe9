"""Inputs that several stage tasks read the same way: the human demonstration a retargeting or
a control stage starts from, and the grasping task of one object."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from artifacts_schema import ArtifactRef, CollisionAssetRecord, GroundTruthRecord, HandTrack, SceneRecord
from artifacts_schema.perception import InteractionTrajectoryRecord
from artifacts_schema.robot import RobotTrajectoryRecord
from gen2real.config.schema import ControlConfig, SceneConfig
from gen2real.errors import MissingResourceError
from gen2real.store import ArtifactStore

#: demo_source → which GroundTruth hand track it reads
GROUND_TRUTH_TRACKS = {"ground_truth": "hand_rendered", "ground_truth_clean": "hand_clean"}


@dataclass(frozen=True)
class HumanDemo:
    """The human hand trajectory a stage starts from, with its timing and the object poses that
    go with it (world frame)."""

    times: np.ndarray  # (T,) s
    fps: float
    hand: HandTrack
    T_world_object: np.ndarray  # (T, 4, 4)


def human_demo(store: ArtifactStore, demo_source: str, source: ArtifactRef | str) -> HumanDemo:
    """The parsed InteractionTrajectory (``demo_source=parsed``) or one of the GroundTruth tracks
    (the evaluation modes ``ground_truth`` and ``ground_truth_clean``) of artifact ``source``."""
    if demo_source == "parsed":
        it = store.read(source, InteractionTrajectoryRecord)
        h = it.hand
        return HumanDemo(it.times, it.fps, HandTrack(h.global_orient, h.transl, h.pose, h.keypoints), it.T_world_object)
    if demo_source not in GROUND_TRUTH_TRACKS:
        raise MissingResourceError(
            f"demo_source={demo_source!r} is not known (parsed | {' | '.join(GROUND_TRUTH_TRACKS)})"
        )
    gt = store.read(source, GroundTruthRecord)
    T_obj = gt.T_world_object_rendered if demo_source == "ground_truth" else gt.T_world_object_clean
    return HumanDemo(np.asarray(gt.times, np.float64), gt.fps, getattr(gt, GROUND_TRUTH_TRACKS[demo_source]), T_obj)


def load_grasp_task(store: ArtifactStore, demo_source: str, robot_trajectory: ArtifactRef, scene: ArtifactRef,
                    robot_name: str, control: ControlConfig, scene_config: SceneConfig):  # fmt: skip
    """The grasping task of one object (anchor, object reference, the object and its rest pose)
    and the RobotTrajectory record it was built from."""
    from gen2real.control import grasp_task
    from gen2real.objects import ObjectCatalog
    from gen2real.robot.config import RobotConfig
    from gen2real.sim import ObjectBody

    rt = store.read(robot_trajectory, RobotTrajectoryRecord)
    demo = human_demo(store, demo_source, rt.source_id)
    sc = store.read(scene, SceneRecord)
    col = store.read(sc.collision_asset_id, CollisionAssetRecord)
    mesh = ObjectCatalog().get(rt.object_id).load_mesh()
    obj = ObjectBody((mesh.vertices, mesh.faces), col.parts, col.mass)
    robot = RobotConfig.load(robot_name)
    if demo_source == "parsed":  # the Scene's true pose is GroundTruth: place the object where perception found it
        from gen2real.scene.stage import settle_on_table

        T_rest = settle_on_table(obj, scene_config, demo.T_world_object[0])
    else:
        T_rest = sc.T_world_object
    return grasp_task(robot, rt, demo.T_world_object, obj, scene_config, T_rest, control), rt
