"""Everything about a run that can be known before its first stage: one check for the CLI and
the flow alike."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from flows.stages import STAGES, Stage, planned, stage_names
from gen2real.config import load_config
from gen2real.config.schema import Gen2RealConfig
from gen2real.demo.language import GraspStrategy, StrategyBook
from gen2real.errors import Gen2RealError, RunCheckError
from gen2real.objects import ObjectCatalog
from gen2real.robot.config import RobotConfig
from tasks.identity import check_backend

#: the demo sources that read the synthetic demonstrator's GroundTruth
GROUND_TRUTH_SOURCES = ("ground_truth", "ground_truth_clean")


@dataclass(frozen=True)
class RunPlan:
    """A validated run: its config, the stages it will run and the plain values they take."""

    object_id: str
    cfg: Gen2RealConfig
    strategy: GraspStrategy
    robot: RobotConfig
    stages: tuple[Stage, ...]
    values: dict[str, Any]

    @property
    def strategy_summary(self) -> dict[str, str]:
        return self.strategy.summary()


def validate_run(
    object_id: str,
    instruction: str | None = None,
    profile: str = "default",
    seed: int = 0,
    overrides: Sequence[str] = (),
    until: str | None = None,
    graph: tuple[Stage, ...] = STAGES,
) -> RunPlan:
    """Check the config, the object, the instruction, the robot, ``until`` and every planned
    stage's backend (weights present and readable, service URL well formed, API keys set).

    Raises:
        Gen2RealError: the first problem found, naming the stage where one is concerned.
    """
    cfg = load_config(profile, list(overrides))
    info = ObjectCatalog().get(object_id)
    strategy = StrategyBook().choose(object_id, instruction, info.name)
    robot = RobotConfig.load(cfg.retarget.robot)
    if cfg.demo_source in GROUND_TRUTH_SOURCES and cfg.video.backend != "synthetic":
        raise RunCheckError(
            f"demo_source={cfg.demo_source} reads the synthetic demonstrator's GroundTruth, which "
            f"video.backend={cfg.video.backend} does not make; use demo_source=parsed"
        )
    names = stage_names(graph)
    if until is not None and until not in names:
        raise RunCheckError(f"until={until!r} is not a stage; stages: {', '.join(names)}")
    stages = planned(cfg, graph, until)
    if until is not None and until not in stage_names(stages):
        when = next(s for s in graph if s.name == until).when.__name__.replace("_", " ")
        raise RunCheckError(f"until={until!r}: stage {until} does not run in this config (it runs when {when})", until)
    if {"policy", "policy_absolute", "evaluate"} & set(stage_names(stages)):
        try:  # a hand that retargets may still not simulate (a URDF without the floating wrist)
            robot.check_simulation()
        except Gen2RealError as exc:
            first = next(s.name for s in stages if s.name in ("policy", "policy_absolute", "evaluate"))
            raise RunCheckError(f"stage {first}: {exc}", first) from exc
    if "rollout" in stage_names(stages):
        untrained = [v for v in cfg.rollout.variants if v != "replay" and v not in cfg.evaluate.variants]
        if untrained:
            raise RunCheckError(f"stage rollout: rollout.variants {untrained} have no trained policy: add them to "
                                "evaluate.variants, or roll out replay", "rollout")  # fmt: skip
    for stage in stages:
        config = stage.stage_config(cfg)
        if config is None:
            continue
        try:
            check_backend(stage.name, config)
        except Gen2RealError as exc:
            raise RunCheckError(f"stage {stage.name}: {exc}", stage.name) from exc
    values = {"object_id": object_id, "instruction": instruction, "strategy": strategy.as_dict(), "seed": seed,
              "demo_source": cfg.demo_source, "robot_digest": robot.digest()}  # fmt: skip
    return RunPlan(object_id, cfg, strategy, robot, stages, values)
