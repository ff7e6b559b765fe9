"""What the control stages share (tasks.common): the grasping task, built once per process for the
same inputs (the policy, evaluate and rollout stages of a run share one grasp closure), and the
policy folders, refused for a policy trained on another anchor."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

import tasks.common as common
from artifacts_schema import ArtifactRef
from gen2real.config.schema import ControlConfig, SceneConfig
from gen2real.errors import ConfigError


@pytest.fixture()
def builds(monkeypatch):
    calls = []

    def build(store, demo_source, rt, scene, robot, control, scene_config, strategy=None):
        calls.append((rt.id, control.hold_seconds, strategy))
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
    # the instruction's part steers the grasp search: another strategy is another anchor
    rim = {"name": "rim_pinch", "object_id": "065-g_cups"}
    common.load_grasp_task(store, "parsed", _ref("b"), scene, "inspire_right", ctl, sc, rim)
    assert len(builds) == 5 and builds[-1][2] == rim
    assert common.load_grasp_task(store, "parsed", _ref("b"), scene, "inspire_right", ctl, sc, dict(rim)) is not None
    assert len(builds) == 5
    for i in "cdef":  # past the memo's size the oldest goes
        common.load_grasp_task(store, "parsed", _ref(i), scene, "inspire_right", ctl, sc)
    assert len(common._TASKS) == common._TASKS_KEPT
    common.load_grasp_task(store, "parsed", _ref("a"), scene, "inspire_right", ctl, sc)
    assert len(builds) == 10


def test_a_policy_trained_on_another_anchor_is_refused(tmp_path):
    closure = {"grasp_step": 41, "search": {"chosen": 29, "robustness": {"chosen_success": 0.9375}}}
    manifests = {"a" * 64: SimpleNamespace(metrics={"anchor_closure": closure})}
    store = SimpleNamespace(get=lambda i: SimpleNamespace(path=lambda name: tmp_path / name),
                            manifest=lambda i: manifests[i])  # fmt: skip
    refs = {"residual": ArtifactRef(id="a" * 64, type="Policy", schema_version=1)}
    same = {"grasp_step": 41, "search": {"chosen": 29, "robustness": {"chosen_success": 0.9375}}}
    out = common.policy_folders(store, "evaluate", ("residual", "replay"), refs, same)
    assert out == {"residual": tmp_path, "replay": None}
    other = {"grasp_step": 41, "search": {"chosen": 32, "robustness": {"chosen_success": 1.0}}}
    with pytest.raises(ConfigError, match=r"trained on another anchor.*29 vs 32"):
        common.policy_folders(store, "evaluate", ("residual",), refs, other)
    assert common.policy_folders(store, "rollout", ("replay",), {}, other) == {"replay": None}


def test_a_demonstration_that_never_lifts_its_object_is_refused_with_what_to_look_at():
    import numpy as np

    from gen2real.errors import NoLiftError
    from gen2real.trajectory import ObjectTrajectory

    T = np.repeat(np.eye(4)[None], 60, axis=0)
    T[:, 2, 3] = 0.05 + 0.004 * np.sin(np.linspace(0, 3, 60))  # a parse stuck on the table: 4 mm of noise
    with pytest.raises(NoLiftError, match=r"040_large_marker .*never lifts.*2% of its frames parsed"):
        common.lift_check(ObjectTrajectory(T, 30.0), 0.005, "040_large_marker", "a3be2d8f16bb" * 2, 1 / 60)
    T[40:, 2, 3] += np.linspace(0.0, 0.1, 20)  # lifted 10 cm: a grasp to learn
    common.lift_check(ObjectTrajectory(T, 30.0), 0.005, "040_large_marker", "a3be2d8f16bb" * 2)
