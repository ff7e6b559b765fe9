"""Inputs that several stage tasks read the same way: the human demonstration a retargeting or
a control stage starts from, and the grasping task of one object."""

from __future__ import annotations

import json
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from artifacts_schema import ArtifactRef, CollisionAssetRecord, GroundTruthRecord, SceneRecord
from artifacts_schema.perception import InteractionTrajectoryRecord
from artifacts_schema.robot import RobotTrajectoryRecord
from gen2real.config.schema import ControlConfig, SceneConfig
from gen2real.errors import ConfigError, MissingResourceError, NoLiftError
from gen2real.store import ArtifactStore
from gen2real.trajectory import HandTrajectory, ObjectTrajectory

#: demo_source → which GroundTruth hand and object trajectories it reads
GROUND_TRUTH_TRACKS = {"ground_truth": ("hand_rendered", "object_rendered"),
                       "ground_truth_clean": ("hand_clean", "object_clean")}  # fmt: skip


@dataclass(frozen=True)
class HumanDemo:
    """The human hand trajectory a stage starts from and the object's that goes with it (both
    world frame, one frame rate: ``hand.times`` are the demonstration's)."""

    hand: HandTrajectory
    object: ObjectTrajectory


def human_demo(store: ArtifactStore, demo_source: str, source: ArtifactRef | str) -> HumanDemo:
    """The parsed InteractionTrajectory (``demo_source=parsed``) or one of the GroundTruth tracks
    (the evaluation modes ``ground_truth`` and ``ground_truth_clean``) of artifact ``source``."""
    if demo_source == "parsed":
        it = store.read(source, InteractionTrajectoryRecord)
        return HumanDemo(it.hand, it.object)
    if demo_source not in GROUND_TRUTH_TRACKS:
        raise MissingResourceError(
            f"demo_source={demo_source!r} is not known (parsed | {' | '.join(GROUND_TRUTH_TRACKS)})"
        )
    gt = store.read(source, GroundTruthRecord)
    hand, obj = GROUND_TRUTH_TRACKS[demo_source]
    return HumanDemo(getattr(gt, hand), getattr(gt, obj))


#: the last grasping tasks built in this process (content key → (task, record)): the policy, evaluate
#: and rollout stages of one run build the same task, and its grasp closure's search replays hundreds
#: of trials; every input is an immutable artifact or a config value, all in the key
_TASKS: OrderedDict[tuple, tuple] = OrderedDict()
_TASKS_KEPT = 4


def load_grasp_task(store: ArtifactStore, demo_source: str, robot_trajectory: ArtifactRef, scene: ArtifactRef,
                    robot_name: str, control: ControlConfig, scene_config: SceneConfig,
                    strategy: dict | None = None):  # fmt: skip
    """The grasping task of one object (anchor, object reference, the object and its rest pose)
    and the RobotTrajectory record it was built from (the same object again for the same inputs
    in one process, :data:`_TASKS`)."""
    from gen2real.control import CONTROL_STAGE_VERSION

    key = (store.url, demo_source, robot_trajectory.id, scene.id, robot_name, control.model_dump_json(),
           scene_config.model_dump_json(), CONTROL_STAGE_VERSION, json.dumps(strategy, sort_keys=True))  # fmt: skip
    if key in _TASKS:
        _TASKS.move_to_end(key)
        return _TASKS[key]
    out = _build_grasp_task(store, demo_source, robot_trajectory, scene, robot_name, control, scene_config, strategy)
    _TASKS[key] = out
    while len(_TASKS) > _TASKS_KEPT:
        _TASKS.popitem(last=False)
    return out


def lift_check(obj: ObjectTrajectory, lift_threshold: float, object_id: str, source_id: str,
               parsed_valid: float | None = None) -> None:  # fmt: skip
    """Raise :class:`NoLiftError` when the demonstration's object never rises ``lift_threshold``
    above its first pose (``parsed_valid``: the share of frames where the parse found hand and
    object, when a refinement filled in the rest). A grasping policy trained on it would learn to
    leave the object where it is, and "succeed" in every trial whose object does not fall over."""
    z = obj.T_object[:, 2, 3] - obj.T_object[0, 2, 3]
    if (z > lift_threshold).any():
        return
    valid = float(np.mean(obj.valid)) if parsed_valid is None else parsed_valid
    raise NoLiftError(
        f"the demonstration of {object_id} (InteractionTrajectory {source_id[:12]}) never lifts the object: it "
        f"rises at most {max(z.max(), 0.0) * 1000:.1f} mm, under control.anchor.lift_threshold "
        f"{lift_threshold * 1000:.0f} mm ({valid:.0%} of its frames parsed). There is no grasp to learn; "
        f"look at the parse (its ObjectTrajectory's valid_fraction: an object lost once the hand reached it "
        f"stays where it was) or at the video"
    )


def _build_grasp_task(store: ArtifactStore, demo_source: str, robot_trajectory: ArtifactRef, scene: ArtifactRef,
                      robot_name: str, control: ControlConfig, scene_config: SceneConfig,
                      strategy: dict | None = None):  # fmt: skip
    from gen2real.control import grasp_task
    from gen2real.objects import ObjectCatalog
    from gen2real.objects.symmetry import body_axis
    from gen2real.robot.config import RobotConfig
    from gen2real.sim import ObjectBody

    rt = store.read(robot_trajectory, RobotTrajectoryRecord)
    demo = human_demo(store, demo_source, rt.source_id)
    sc = store.read(scene, SceneRecord)
    col = store.read(sc.collision_asset_id, CollisionAssetRecord)
    info = ObjectCatalog().get(rt.object_id)
    mesh = info.load_mesh()
    obj = ObjectBody((mesh.vertices, mesh.faces), col.parts, col.mass)
    robot = RobotConfig.load(robot_name)
    if demo_source == "parsed":  # the Scene's true pose is GroundTruth: place the object where perception found it
        from gen2real.scene.stage import settle_on_table

        T_rest = settle_on_table(obj, scene_config, demo.object.T_object[0], snap=True)
    else:
        T_rest = sc.T_world_object
    if demo_source == "parsed":
        parsed = store.manifest(store.resolve(rt.source_id)).metrics.get("parsed_valid_fraction")
        lift_check(demo.object, control.anchor.lift_threshold, rt.object_id, rt.source_id, parsed)
    axis = body_axis(mesh, info.upright)
    part = grasp_type = None
    if strategy is not None:  # the part the instruction asked for: trials count contacts on it, the search aims there
        from gen2real.demo.language import GraspStrategy

        chosen = GraspStrategy.from_dict(strategy)
        part, grasp_type = chosen.part, chosen.grasp_type
    return grasp_task(robot, rt, demo.object.T_object, obj, scene_config, T_rest, control, axis, part,
                      grasp_type), rt  # fmt: skip


def policy_folders(
    store: ArtifactStore, stage: str, variants, refs: dict[str, ArtifactRef | None], closure: dict | None = None
) -> dict[str, Path | None]:
    """Variant → the folder of its stored policy (``replay`` needs none), for the variants a
    stage runs; a variant without its trained policy is a clear error naming the stage. With the
    stage's grasp ``closure`` (its task's), a policy trained on another anchor is one too: a
    residual means nothing on an anchor it was not trained on (the grasp search's robustness
    trials run in ``control.randomize``'s world, so the same trajectory under another
    ``control`` can close on another grasp)."""
    out: dict[str, Path | None] = {}
    for v in variants:
        if v != "replay" and refs.get(v) is None:
            raise ValueError(f"{stage}: variant {v} needs its trained policy (add it to evaluate.variants)")
        if v == "replay":
            out[v] = None
            continue
        art = store.get(refs[v].id)
        trained = store.manifest(refs[v].id).metrics.get("anchor_closure")
        if closure is not None and trained is not None and json.loads(json.dumps(closure)) != trained:
            raise ConfigError(f"{stage}: the {v} policy {refs[v].short} was trained on another anchor than this "
                              f"stage's (grasp closure {trained.get('search', {}).get('chosen')} vs "
                              f"{closure.get('search', {}).get('chosen')}): give it the control config it was "
                              "trained with")  # fmt: skip
        out[v] = Path(art.path("policy.zip")).parent
    return out
