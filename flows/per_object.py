"""The per-object flow: image + instruction → ... → evaluation. Today: collision, scene, video, depth,
parse, align (and, where the video has GroundTruth, the perception-quality evaluation), retarget
(from the human trajectory named by config ``demo_source``: the parsed one by default), policy
(one per trained variant) and evaluate.

Each stage is a cached task; the flow only wires artifact references between them and
records, per stage, its final state (``Completed``, ``Cached`` or ``Failed``), artifact id
and wall seconds.
"""

from __future__ import annotations

import time
from typing import Any

from prefect import flow
from prefect.runtime import flow_run
from prefect.states import State

from gen2real.config import load_config
from gen2real.demo.language import StrategyBook
from gen2real.errors import ConfigError
from gen2real.home import Home
from gen2real.objects import ObjectCatalog
from gen2real.robot.config import RobotConfig
from tasks import Runtime, bind
from tasks.control import evaluate_task, policy_task
from tasks.depth import depth_task
from tasks.perception import align_task, parse_task, perception_quality_task
from tasks.retarget import GROUND_TRUTH_TRACKS, retarget_task
from tasks.runtime import result_storage
from tasks.scene import collision_task, scene_task
from tasks.video import video_task


class StageFailedError(RuntimeError):
    """A stage failed; ``summary`` holds the rows of the stages that ran."""

    def __init__(self, message: str, summary: dict[str, Any]):
        super().__init__(message)
        self.summary = summary


STAGES = ("collision", "scene", "video", "depth", "parse", "align", "perception_quality", "retarget", "policy",
          "policy_absolute", "evaluate")  # fmt: skip


class _Until(Exception):
    """Raised after the stage named by ``until`` to end the flow there."""


class _Stop(Exception):
    """Raised after a failed stage: the run ends, ``finish`` reports the failure."""


class _Rows(list):
    """The summary rows, and the stage after which the flow stops (``until``)."""

    until: str | None = None


def _run_stage(name: str, task, rows: list[dict[str, Any]], **kwargs: Any):
    t0 = time.perf_counter()
    state: State = task(**kwargs, return_state=True)
    seconds = time.perf_counter() - t0
    row = {"name": name, "state": state.name, "artifact_id": None, "seconds": round(seconds, 3)}
    rows.append(row)
    if state.is_failed() or state.is_crashed() or state.is_cancelled():
        row["state"] = "Failed"
        err = state.result(raise_on_failure=False)
        row["error"] = f"{type(err).__name__}: {err}" if isinstance(err, BaseException) else str(err)
        return None
    ref = state.result()
    if isinstance(ref, dict):  # a stage writing several artifacts: the first is its main one
        row["artifact_id"] = next(iter(ref.values())).id
        row["artifacts"] = {role: r.id for role, r in ref.items()}
    else:
        row["artifact_id"] = ref.id
    if row["state"] not in ("Completed", "Cached"):
        row["state"] = "Completed"
    if getattr(rows, "until", None) == name:
        raise _Until
    return ref


@flow(name="gen2real-object", log_prints=True, validate_parameters=True)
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
    t0 = time.perf_counter()
    cfg = load_config(profile, overrides or [])
    info = ObjectCatalog().get(object_id)  # unknown id: a clear error before any stage runs
    strategy = StrategyBook().choose(object_id, instruction, info.name)  # so is an unfit instruction
    robot = RobotConfig.load(cfg.retarget.robot)  # and an unknown or broken robot config
    if cfg.demo_source in GROUND_TRUTH_TRACKS and cfg.video.backend != "synthetic":
        raise ConfigError(
            f"demo_source={cfg.demo_source} reads the synthetic demonstrator's GroundTruth, which "
            f"video.backend={cfg.video.backend} does not make; use demo_source=parsed"
        )
    runtime = Runtime.create(Home.from_env(), cfg.store.root)
    rows = _Rows()
    rows.until = until
    summary: dict[str, Any] = {
        "flow_run_id": str(flow_run.get_id()),
        "object": object_id,
        "instruction": instruction,
        "profile": profile,
        "seed": seed,
        "demo_source": cfg.demo_source,
        "store": runtime.store_url,
        "stages": rows,
    }

    if until is not None and until not in STAGES:
        raise ConfigError(f"until={until!r} is not a stage; stages: {', '.join(STAGES)}")

    def finish() -> dict[str, Any]:
        summary["seconds"] = round(time.perf_counter() - t0, 3)
        failed = [r for r in rows if r["state"] == "Failed"]
        if failed:
            raise StageFailedError(f"stage {failed[0]['name']} failed: {failed[0].get('error')}", summary)
        return summary

    def stages() -> dict[str, Any]:
        storage = result_storage(runtime)

        def step(name: str, task, **kwargs: Any):
            """Run one cached stage; a failed one ends the run (``_Stop``), its row recorded."""
            ref = _run_stage(name, bind(task, runtime, storage), rows, runtime=runtime, **kwargs)
            if ref is None:
                raise _Stop
            return ref

        collision = step("collision", collision_task, object_id=object_id, config=cfg.collision)
        scene = step("scene", scene_task, object_id=object_id, collision=collision, config=cfg.scene, seed=seed)
        video = step("video", video_task, object_id=object_id, instruction=instruction, strategy=strategy.as_dict(),
                     scene=scene, config=cfg.video, scene_config=cfg.scene, seed=seed)  # fmt: skip
        depth = step("depth", depth_task, video=video["video"], scene=scene, ground_truth=video.get("ground_truth"),
                     config=cfg.depth, seed=seed)  # fmt: skip
        source = video.get("ground_truth")
        if cfg.demo_source == "parsed":
            parsed = step("parse", parse_task, object_id=object_id, video=video["video"], depth=depth,
                          config=cfg.parse, seed=seed)  # fmt: skip
            source = step("align", align_task, object_id=object_id, video=video["video"], depth=depth, scene=scene,
                          hand_trajectory=parsed["hand"], object_trajectory=parsed["object"], config=cfg.align,
                          seed=seed)  # fmt: skip
            if video.get("ground_truth") is not None:  # evaluation only: nothing downstream reads it
                step("perception_quality", perception_quality_task, object_id=object_id, interaction=source,
                     ground_truth=video["ground_truth"], seed=seed)  # fmt: skip
        robot_trajectory = step("retarget", retarget_task, object_id=object_id, demo_source=cfg.demo_source,
                                source=source, scene=scene, config=cfg.retarget, robot_digest=robot.digest(),
                                scene_config=cfg.scene)  # fmt: skip
        common = dict(object_id=object_id, demo_source=cfg.demo_source, robot_trajectory=robot_trajectory, seed=seed,
                      scene=scene, control=cfg.control, retarget=cfg.retarget, scene_config=cfg.scene)  # fmt: skip
        policies = {}
        for mode in ("residual", "absolute"):  # one policy per trained variant the evaluation compares
            if mode in cfg.evaluate.variants:
                name = "policy" if mode == "residual" else "policy_absolute"
                policies[mode] = step(name, policy_task, config=cfg.policy.model_copy(update={"mode": mode}), **common)
        step("evaluate", evaluate_task, config=cfg.evaluate, residual_policy=policies.get("residual"),
             absolute_policy=policies.get("absolute"), **common)  # fmt: skip
        return finish()

    try:
        return stages()
    except (_Until, _Stop):
        return finish()
