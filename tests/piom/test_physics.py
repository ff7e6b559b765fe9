"""PIOM's physics step: a hand pushed into the object comes out, smoothly; a hand outside stays put."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from gen2real.config import load_config
from gen2real.hand import HandModel
from gen2real.hand.limits import JointLimits
from gen2real.piom.physics import (
    _crossing,
    _finger_columns,
    deepest,
    depenetrate,
    distal_distances,
    finger_distances,
    keep_contact,
    open_fingers,
    physics_step,
    skin_points,
)
from tests.piom.synthetic import RADIUS, clean_sequence, sphere_sdf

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
    off = load_config("quick", ["piom.physics.depenetrate=false", "piom.physics.open_fingers=false"]).piom.physics
    same, summary = physics_step(pushed, obj, sphere_sdf, hand_model, off)
    assert same is pushed and summary == {}
    on = load_config("quick", ["piom.physics.max_shift_m=0.002", "piom.physics.open_fingers=false"]).piom.physics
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


RING, LITTLE = 3, 4  # FINGER_ORDER indices


def _ring_on_a_sphere(hand_model, seed: int = 0, frames: int = 60):
    """A clean hand curling its fingers, a sphere held against its ring fingertip from the palm side in
    every frame, and that hand with the ring and little fingers opened (the network's mistake on the
    drill)."""
    hand, obj = clean_sequence(np.random.default_rng(seed), frames).trajectories(15.0)
    limits = JointLimits(dtype=torch.float64)
    curl = torch.zeros((frames, 15, 3), dtype=torch.float64)
    curl[..., 1] = torch.linspace(0.1, 0.8, frames)[:, None]  # anatomical flexion, closing over the sequence
    hand = replace(hand, pose=limits.from_local(curl).numpy()).with_keypoints()
    palm = -Rotation.from_rotvec(hand.global_orient).as_matrix()[:, :, 2]
    centre = hand.keypoints[:, 19] + palm * RADIUS
    for _ in range(3):  # the ring's distal segment 1 mm off the surface
        T = obj.T_object.copy()
        T[:, :3, 3] = centre
        obj = replace(obj, T_object=T)
        d = distal_distances(skin_points(hand, hand_model), obj, sphere_sdf, hand_model)
        centre = centre - palm * (d[:, RING : RING + 1] - 0.001)
    opened = curl.clone()
    for f in (RING, LITTLE):
        opened[:, [c // 3 for c in _finger_columns(f)[::3]], 1] *= 0.2
    return hand, replace(hand, pose=limits.from_local(opened).numpy()).with_keypoints(), obj


def test_a_finger_the_network_lifted_off_the_surface_the_parse_touched_is_put_back(hand_model):
    parsed, net, obj = _ring_on_a_sphere(hand_model)
    d_parsed = distal_distances(skin_points(parsed, hand_model), obj, sphere_sdf, hand_model)
    d_net = distal_distances(skin_points(net, hand_model), obj, sphere_sdf, hand_model)
    touched = (d_parsed[:, RING] <= 0.005) & (d_net[:, RING] > 0.01)
    assert touched.sum() > 10  # the opened ring finger left the sphere the parse had it on
    kept, info = keep_contact(net, parsed, obj, obj, sphere_sdf, hand_model)
    d_kept = distal_distances(skin_points(kept, hand_model), obj, sphere_sdf, hand_model)
    back = np.abs(d_kept[touched, RING])
    assert np.median(back) < 0.001 and back.max() < 0.006  # the ramp's edges may press in: the translation's job
    assert info.distance_after_mm < 0.2 * info.distance_before_mm
    # only the lifted fingers moved, and only their joints: the wrist and the other fingers are the network's
    assert np.array_equal(kept.transl, net.transl) and np.array_equal(kept.global_orient, net.global_orient)
    still = [c for f in (0, 1, 2) for c in _finger_columns(f)]
    assert np.array_equal(kept.pose[:, still], net.pose[:, still])
    assert not np.allclose(kept.keypoints, net.keypoints)  # keypoints follow the new pose
    # the fraction ramps in and out (no jump a simulator would feel as jerk)
    assert np.abs(np.diff(info.fraction, axis=0)).max() <= 1 / 7 + 1e-9
    assert info.fraction.min() >= 0.0 and info.fraction.max() <= 1.0


def test_keeping_contact_changes_nothing_without_a_lost_contact(hand_model):
    parsed, net, obj = _ring_on_a_sphere(hand_model, seed=1)
    same, info = keep_contact(parsed, parsed, obj, obj, sphere_sdf, hand_model)  # the network agreed
    assert (
        same is parsed and not info.fraction.any() and info.summary("contact_kept")["contact_kept_finger_frames"] == 0
    )
    far = obj.T_object.copy()
    far[:, 2, 3] += 0.5  # the parse touched nothing
    away = replace(obj, T_object=far)
    same, _ = keep_contact(net, parsed, away, away, sphere_sdf, hand_model)
    assert same is net
    # frames where the parse saw no hand are no evidence
    blind = replace(parsed, valid=np.zeros(parsed.frames, bool))
    same, _ = keep_contact(net, blind, obj, obj, sphere_sdf, hand_model)
    assert same is net


def test_the_physics_step_keeps_contact_only_with_the_parse_and_when_asked(hand_model):
    parsed, net, obj = _ring_on_a_sphere(hand_model, seed=2)
    cfg = load_config("quick", ["piom.physics.depenetrate=false", "piom.physics.open_fingers=false"]).piom.physics
    same, summary = physics_step(net, obj, sphere_sdf, hand_model, cfg)  # no parse given
    assert same is net and summary == {}
    kept, summary = physics_step(net, obj, sphere_sdf, hand_model, cfg, parsed=(parsed, obj))
    assert summary["contact_kept_finger_frames"] > 0 and not np.array_equal(kept.pose, net.pose)
    off = load_config(
        "quick",
        ["piom.physics.depenetrate=false", "piom.physics.keep_contact=false", "piom.physics.open_fingers=false"],
    ).piom.physics
    same, summary = physics_step(net, obj, sphere_sdf, hand_model, off, parsed=(parsed, obj))
    assert same is net and summary == {}


def test_a_finger_closed_into_the_object_opens_until_it_is_out(hand_model):
    through, _, obj = _ring_on_a_sphere(hand_model, seed=3)
    palm = -Rotation.from_rotvec(through.global_orient).as_matrix()[:, :, 2]
    T = obj.T_object.copy()
    T[:, :3, 3] -= 0.008 * palm  # the sphere 8 mm into the ring finger's grip
    obj = replace(obj, T_object=T)
    d_in = finger_distances(skin_points(through, hand_model), obj, sphere_sdf, hand_model, distal=False)
    inside = d_in[:, RING] < -0.005
    assert inside.sum() > 30
    out, info = open_fingers(through, obj, sphere_sdf, hand_model)
    d_out = finger_distances(skin_points(out, hand_model), obj, sphere_sdf, hand_model, distal=False)
    assert np.median(d_out[inside, RING]) > -0.001 and d_out[inside, RING].min() > -0.004  # out, resting on it
    assert np.median(d_out[inside, RING]) < 0.003  # not flung open: it still touches
    assert np.array_equal(out.transl, through.transl) and np.array_equal(out.global_orient, through.global_orient)
    assert info.summary("fingers_opened")["fingers_opened_finger_frames"] > 0
    # the whole step: with the fingers opened first, the wrist need not move as far for them
    cfg = load_config("quick", ["piom.physics.keep_contact=false"]).piom.physics
    _, summary = physics_step(through, obj, sphere_sdf, hand_model, cfg)
    moved_only = load_config("quick", ["piom.physics.keep_contact=false", "piom.physics.open_fingers=false"])
    _, translated = physics_step(through, obj, sphere_sdf, hand_model, moved_only.piom.physics)
    assert summary["depenetration_mean_shift_mm"] < 0.5 * translated["depenetration_mean_shift_mm"]


def test_the_crossing_search_poses_the_grid_in_one_pass_and_finds_the_first_crossing():
    # five independent "fingers" whose distance falls linearly with the fraction s of the step and
    # crosses zero at s = (0.13, 0.5, 0.91, never, at once); pose column f holds finger f's s
    cross = np.array([0.13, 0.5, 0.91, 2.0, -1.0])
    T = 4
    pose = np.zeros((T, 45))
    step = np.zeros((T, 45))
    for f in range(5):
        step[:, _finger_columns(f)[0]] = 1.0
    calls = []

    def distance(poses):  # (K, T, 45) -> (K, T, 5)
        calls.append(len(poses))
        s = np.stack([poses[..., _finger_columns(f)[0]] for f in range(5)], -1)
        return cross - s

    start = np.tile(cross, (T, 1))  # the distances at s = 0
    found = _crossing(distance, pose, step, steps=11, bisections=5, inward=True, start=start)
    assert calls[0] == 10  # the grid's ten fractions after 0, in one pass; s = 0 is not posed again
    assert calls[1:] == [1] * 5  # then one pass per bisection
    # the first fraction on or past the crossing, to within the grid step / 2^5
    np.testing.assert_allclose(found[:, :3], np.tile(cross[:3], (T, 1)), atol=0.1 / 32 + 1e-12)
    assert (found[:, :3] >= cross[:3] - 1e-12).all()
    assert np.allclose(found[:, 3], 1.0)  # never crosses: its nearest approach, the end of the way
    assert np.allclose(found[:, 4], 0.0)  # already inside at s = 0
