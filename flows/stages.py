"""The stage graph of the per-object flow, declared once as data.

Each :class:`Stage` names its task, the earlier stages' artifacts it takes (by role), its config
section, the run's plain values it takes, and when it runs. The flow walks :data:`STAGES` in
order; ``--until``, the CLI's up-front checks (:func:`flows.validate.validate_run`),
``gen2real stages``, the README's stage table and the tests all read it. Adding a stage is one
entry here plus one thin task in ``tasks/``.

Artifact sources (:attr:`Stage.inputs`) name an earlier stage's output: ``"scene"`` (its only
artifact), ``"video.ground_truth"`` (one role of a stage writing several), ``"a | b"`` (the first of
these that the run made: ``retarget`` reads the aligned trajectory when perception ran, else the
GroundTruth) and a trailing ``?`` for an optional input (``None`` when absent).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from pydantic import BaseModel

from gen2real.config.schema import Gen2RealConfig


def always(cfg: Gen2RealConfig) -> bool:
    return True


def parsed(cfg: Gen2RealConfig) -> bool:
    """Perception runs: retargeting reads the parsed trajectory (``demo_source=parsed``)."""
    return cfg.demo_source == "parsed"


def parsed_with_ground_truth(cfg: Gen2RealConfig) -> bool:
    """Perception runs on a video that has GroundTruth to score it against (the synthetic backend)."""
    return parsed(cfg) and cfg.video.backend == "synthetic"


def refined_by_piom(cfg: Gen2RealConfig) -> bool:
    """PIOM refines the parsed trajectory (``piom.backend`` model or offset; off: retarget reads the parse)."""
    return parsed(cfg) and cfg.piom.backend != "off"


def trains(mode: str) -> Callable[[Gen2RealConfig], bool]:
    """The policy variant ``mode`` is trained: the evaluation compares it."""

    def when(cfg: Gen2RealConfig) -> bool:
        return mode in cfg.evaluate.variants

    when.__name__ = f"evaluate.variants has {mode}"
    return when


@dataclass(frozen=True)
class Stage:
    """One stage of the per-object flow.

    Attributes:
        name: the stage name (the summary's row, ``--until``'s value).
        task: its Prefect task, or where it lives (``"tasks.scene:scene_task"``, imported when
            the stage runs, so that checking a run or listing the graph imports no stage code).
        outputs: role → artifact type of what it writes (one role: the task returns one ref).
        config: the config section passed as ``config`` (dotted path in :class:`Gen2RealConfig`).
        config_update: fields set on that section for this stage (``policy_absolute``'s mode).
        inputs: task parameter → artifact source (see the module docstring).
        sections: task parameter → another config section it reads (``scene_config``: ``scene``).
        values: task parameter → a plain value of the run (``object_id``, ``seed``, ``instruction``,
            ``strategy``, ``demo_source``, ``robot_digest``).
        when: whether the stage runs under a config (a named predicate; all are known up front).
    """

    name: str
    task: Any
    outputs: Mapping[str, str]
    config: str | None = None
    config_update: Mapping[str, Any] = field(default_factory=dict)
    inputs: Mapping[str, str] = field(default_factory=dict)
    sections: Mapping[str, str] = field(default_factory=dict)
    values: tuple[str, ...] = ()
    when: Callable[[Gen2RealConfig], bool] = always

    def load(self):
        """The stage's Prefect task (imported on first use when given as ``"module:name"``)."""
        if isinstance(self.task, str):
            module, _, name = self.task.partition(":")
            return getattr(importlib.import_module(module), name)
        return self.task

    @property
    def task_name(self) -> str:
        return self.task.rpartition(":")[2] if isinstance(self.task, str) else self.task.name

    def stage_config(self, cfg: Gen2RealConfig) -> BaseModel | None:
        """This stage's ``config`` argument under ``cfg``."""
        if self.config is None:
            return None
        section = section_of(cfg, self.config)
        return section.model_copy(update=dict(self.config_update)) if self.config_update else section

    def kwargs(self, cfg: Gen2RealConfig, values: Mapping[str, Any], made: Mapping[str, Any]) -> dict[str, Any]:
        """The task's keyword arguments: config, other sections, run values and parent refs.

        Args:
            values: the run's plain values by name.
            made: stage name → what it returned (one ref, or role → ref).
        """
        out: dict[str, Any] = {name: values[name] for name in self.values}
        if self.config is not None:
            out["config"] = self.stage_config(cfg)
        out.update({param: section_of(cfg, path) for param, path in self.sections.items()})
        for param, source in self.inputs.items():
            out[param] = resolve(source, made, f"{self.name}.{param}")
        return out


def section_of(cfg: Gen2RealConfig, path: str) -> BaseModel:
    node: Any = cfg
    for part in path.split("."):
        node = getattr(node, part)
    return node


def _alternatives(source: str) -> tuple[list[str], bool]:
    optional = source.endswith("?")
    return [s.strip() for s in source.rstrip("?").split("|")], optional


def resolve(source: str, made: Mapping[str, Any], where: str) -> Any:
    """The artifact ref an input source names among the stages ``made`` so far."""
    alternatives, optional = _alternatives(source)
    for alt in alternatives:
        stage, _, role = alt.partition(".")
        if stage not in made:
            continue
        result = made[stage]
        if not role:
            return next(iter(result.values())) if isinstance(result, dict) else result
        if isinstance(result, dict) and role in result:
            return result[role]
    if optional:
        return None
    raise KeyError(f"{where}: none of {' | '.join(alternatives)} was made by an earlier stage")


STAGES: tuple[Stage, ...] = (
    Stage("collision", "tasks.collision:collision_task", {"collision": "CollisionAsset"}, config="collision",
          values=("object_id",)),
    Stage("scene", "tasks.scene:scene_task", {"scene": "Scene"}, config="scene", inputs={"collision": "collision"},
          values=("object_id", "seed")),
    Stage("video", "tasks.video:video_task", {"video": "Video", "ground_truth": "GroundTruth"}, config="video",
          inputs={"scene": "scene"}, sections={"scene_config": "scene"},
          values=("object_id", "instruction", "strategy", "seed")),
    Stage("depth", "tasks.depth:depth_task", {"depth": "DepthVideo"}, config="depth",
          inputs={"video": "video.video", "scene": "scene", "ground_truth": "video.ground_truth?"}, values=("seed",)),
    Stage("parse", "tasks.parse:parse_task", {"hand": "HandTrajectory", "object": "ObjectTrajectory"}, config="parse",
          inputs={"video": "video.video", "depth": "depth"}, values=("object_id", "seed"), when=parsed),
    Stage("align", "tasks.align:align_task", {"interaction": "InteractionTrajectory"}, config="align",
          inputs={"video": "video.video", "depth": "depth", "scene": "scene", "hand": "parse.hand",
                  "object": "parse.object"}, values=("object_id", "seed"), when=parsed),
    Stage("perception_quality", "tasks.perception_quality:perception_quality_task", {"report": "PerceptionReport"},
          inputs={"interaction": "align", "ground_truth": "video.ground_truth"}, values=("object_id", "seed"),
          when=parsed_with_ground_truth),
    Stage("piom", "tasks.piom:piom_task", {"interaction": "InteractionTrajectory"}, config="piom",
          inputs={"interaction": "align", "scene": "scene", "ground_truth": "video.ground_truth?"},
          values=("object_id", "seed"), when=refined_by_piom),
    Stage("retarget", "tasks.retarget:retarget_task", {"robot_trajectory": "RobotTrajectory"}, config="retarget",
          inputs={"source": "piom | align | video.ground_truth", "scene": "scene"}, sections={"scene_config": "scene"},
          values=("object_id", "demo_source", "robot_digest")),
    Stage("policy", "tasks.policy:policy_task", {"policy": "Policy"}, config="policy",
          config_update={"mode": "residual"},
          inputs={"robot_trajectory": "retarget", "scene": "scene"},
          sections={"control": "control", "retarget": "retarget", "scene_config": "scene"},
          values=("object_id", "demo_source", "seed", "strategy"), when=trains("residual")),
    Stage("policy_absolute", "tasks.policy:policy_task", {"policy": "Policy"}, config="policy",
          config_update={"mode": "absolute"},
          inputs={"robot_trajectory": "retarget", "scene": "scene"},
          sections={"control": "control", "retarget": "retarget", "scene_config": "scene"},
          values=("object_id", "demo_source", "seed", "strategy"), when=trains("absolute")),
    Stage("evaluate", "tasks.evaluate:evaluate_task", {"report": "EvalReport"}, config="evaluate",
          inputs={"robot_trajectory": "retarget", "scene": "scene", "residual_policy": "policy?",
                  "absolute_policy": "policy_absolute?"},
          sections={"control": "control", "retarget": "retarget", "scene_config": "scene"},
          values=("object_id", "demo_source", "seed", "strategy")),
    Stage("rollout", "tasks.rollout:rollout_task", {"rollout": "RolloutLog"}, config="rollout",
          inputs={"robot_trajectory": "retarget", "scene": "scene", "residual_policy": "policy?",
                  "absolute_policy": "policy_absolute?", "evaluation": "evaluate?"},
          sections={"control": "control", "retarget": "retarget", "scene_config": "scene"},
          values=("object_id", "demo_source", "seed", "strategy")),
)  # fmt: skip


def stage_names(graph: tuple[Stage, ...] = STAGES) -> tuple[str, ...]:
    return tuple(s.name for s in graph)


def planned(cfg: Gen2RealConfig, graph: tuple[Stage, ...] = STAGES, until: str | None = None) -> tuple[Stage, ...]:
    """The stages that run under ``cfg``, in order, ending with ``until`` when given."""
    out = []
    for stage in graph:
        if stage.when(cfg):
            out.append(stage)
        if stage.name == until:
            break
    return tuple(out)


def describe(graph: tuple[Stage, ...] = STAGES) -> list[dict[str, Any]]:
    """One row per stage: what ``gen2real stages`` prints and the README's table shows."""
    rows = []
    for s in graph:
        rows.append({
            "stage": s.name,
            "task": s.task_name,
            "reads": {param: source for param, source in s.inputs.items()},
            "writes": dict(s.outputs),
            "config": s.config,
            "also reads config": dict(s.sections),
            "runs when": s.when.__name__.replace("_", " ") if s.when is not always else "always",
        })  # fmt: skip
    return rows


def markdown_table(graph: tuple[Stage, ...] = STAGES) -> str:
    """The graph as the README's stage table (``gen2real stages --markdown`` prints it)."""
    lines = ["| # | stage | reads | writes | config | runs when |", "|---|---|---|---|---|---|"]
    for i, r in enumerate(describe(graph)):
        reads = ", ".join(f"`{k}` ← `{v}`".replace("|", "\\|") for k, v in r["reads"].items()) or "-"
        writes = ", ".join(f"`{k}`: {v}" for k, v in r["writes"].items())
        config = ", ".join(f"`{c}`" for c in [r["config"], *r["also reads config"].values()] if c) or "-"
        lines.append(f"| {i} | {r['stage']} | {reads} | {writes} | {config} | {r['runs when']} |")
    return "\n".join(lines) + "\n"
