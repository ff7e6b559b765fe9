"""PIOM's physics step: a hand pushed into the object comes out, smoothly; a hand outside stays put."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gen2real.config import load_config
from gen2real.hand import HandModel
from gen2real.piom.physics import deepest, depenetrate, physics_step, skin_points
from tests.piom.synthetic import clean_sequence, sphere_sdf

pytestmark = pytest.mark.smoke


@pytest.fixture(scope="module")
def hand_model():
    return HandModel(n_points=128)


def _pushed(seed: int, depth_m: float, frames: int = 60):
    hand, obj = clean_sequence(np.random.default_rng(seed), frames).trajectories(15.0)
    down = np.array([0.0, 0.0, depth_m])
    return hand, replace(hand, transl=hand.transl - down, keypoints=hand.keypoints - down), obj


def test_a_hand_pushed_into_the_object_comes_out_smoothly(hand_model):
    clean, pushed, obj = _pushed(1, 0.03)
    out, info = depenetrate(pushed, obj, sphere_sdf, hand_model)
    before = deepest(skin_points(pushed, hand_model), obj, sphere_sdf)
    after = deepest(skin_points(out, hand_model), obj, sphere_sdf)
    assert before.mean() > 0.003  # the push put the fingers millimetres inside
    assert after.mean() < 0.2 * before.mean()
    assert info.depth_after_mm == pytest.approx(after.mean() * 1e3, rel=1e-3, abs=1e-4)
    # only the translation moved: rotation and joints are the network's
    assert np.array_equal(out.global_orient, pushed.global_orient) and np.array_equal(out.pose, pushed.pose)
    assert np.allclose(out.keypoints - pushed.keypoints, info.translation[:, None])
    # no step larger than the limit, and no jump: the second differences are far below the shift
    assert np.linalg.norm(info.translation, axis=1).max() <= 0.01 + 1e-9
    jump = np.linalg.norm(np.diff(info.translation, 2, axis=0), axis=1).max()
    assert jump < 0.25 * np.linalg.norm(info.translation, axis=1).max()
    # the truth does not penetrate, so pushing out moves the hand toward it
    err = lambda h: np.linalg.norm(h.keypoints - clean.keypoints, axis=-1).mean()  # noqa: E731
    assert err(out) < err(pushed)


def test_a_hand_outside_the_object_is_left_where_it_is(hand_model):
    _, lifted, obj = _pushed(2, -0.02)
    assert deepest(skin_points(lifted, hand_model), obj, sphere_sdf).max() == 0.0
    out, info = depenetrate(lifted, obj, sphere_sdf, hand_model)
    assert np.abs(info.translation).max() < 1e-9 and info.depth_before_mm == info.depth_after_mm == 0.0
    assert np.allclose(out.transl, lifted.transl)


def test_the_step_follows_its_config(hand_model):
    _, pushed, obj = _pushed(3, 0.03)
    off = load_config("quick", ["piom.physics.depenetrate=false"]).piom.physics
    same, summary = physics_step(pushed, obj, sphere_sdf, hand_model, off)
    assert same is pushed and summary == {}
    on = load_config("quick", ["piom.physics.max_shift_m=0.002"]).piom.physics
    moved, summary = physics_step(pushed, obj, sphere_sdf, hand_model, on)
    assert summary["depenetration_max_shift_mm"] <= 2.0 + 1e-6
    assert not np.allclose(moved.transl, pushed.transl)
    assert summary["depenetration_depth_after_mm"] < summary["depenetration_depth_before_mm"]
    with pytest.raises(ValueError, match="frames"):
        depenetrate(pushed, replace(obj, T_object=obj.T_object[:10], valid=obj.valid[:10], fitness=obj.fitness[:10]),
                    sphere_sdf, hand_model)  # fmt: skip


def test_settings_that_only_apply_a_model_stay_out_of_the_training_config():
    base = load_config("quick", []).piom
    other = load_config(
        "quick", ["piom.physics.margin_m=0.002", "piom.weights=elsewhere.pt", "piom.backend=offset"]
    ).piom
    assert other != base and other.for_training() == base.for_training()
    assert load_config("quick", ["piom.train.seed=7"]).piom.for_training() != base.for_training()
