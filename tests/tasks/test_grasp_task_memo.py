"""The grasping task is built once per process for the same inputs (tasks.common.load_grasp_task):
the policy, evaluate and rollout stages of a run share one grasp closure."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

import tasks.common as common
from artifacts_schema import ArtifactRef
from gen2real.config.schema import ControlConfig, SceneConfig


@pytest.fixture()
def builds(monkeypatch):
    calls = []

    def build(store, demo_source, rt, scene, robot, control, scene_config):
        calls.append((rt.id, control.hold_seconds))
        return object(), object()

    monkeypatch.setattr(common, "_build_grasp_task", build)
    monkeypatch.setattr(common, "_TASKS", type(common._TASKS)())
    return calls


def _ref(i: str) -> ArtifactRef:
    return ArtifactRef(id=i * 64, type="RobotTrajectory", schema_version=1)


def test_the_same_inputs_build_the_task_once_and_any_change_builds_it_again(builds):
    store, scene = SimpleNamespace(url="/a"), ArtifactRef(id="5" * 64, type="Scene", schema_version=1)
    ctl, sc = ControlConfig(), SceneConfig()
    first = common.load_grasp_task(store, "parsed", _ref("a"), scene, "inspire_right", ctl, sc)
    again = common.load_grasp_task(store, "parsed", _ref("a"), scene, "inspire_right", ControlConfig(), sc)
    assert again is first and len(builds) == 1
    other = ctl.model_copy(update={"hold_seconds": 0.7})
    assert common.load_grasp_task(store, "parsed", _ref("a"), scene, "inspire_right", other, sc) is not first
    common.load_grasp_task(SimpleNamespace(url="/b"), "parsed", _ref("a"), scene, "inspire_right", ctl, sc)
    common.load_grasp_task(store, "parsed", _ref("b"), scene, "inspire_right", ctl, sc)
    assert len(builds) == 4
    for i in "cdef":  # past the memo's size the oldest goes
        common.load_grasp_task(store, "parsed", _ref(i), scene, "inspire_right", ctl, sc)
    assert len(common._TASKS) == common._TASKS_KEPT
    common.load_grasp_task(store, "parsed", _ref("a"), scene, "inspire_right", ctl, sc)
    assert len(builds) == 9
