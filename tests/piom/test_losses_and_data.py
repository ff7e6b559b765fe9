"""PIOM's losses (each term does what the paper says) and its data (perturbations, augmentations)."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from gen2real.hand import HandModel
from gen2real.piom.configuration import PIOMAugmentConfig, PIOMLossConfig, PIOMPerturbConfig
from gen2real.piom.data import (
    Pair,
    augment,
    collate,
    curl_fingers,
    equivalent_target,
    flexion,
    hold_invalid,
    measure_perturbation,
    object_error_m,
    perturb,
    rotation_noise,
    usable_pairs,
    wrist_rotation_error_deg,
)
from gen2real.piom.losses import penetration_depths, piom_loss, smoothness
from gen2real.piom.modeling import hand_points
from tests.piom.synthetic import RADIUS, clean_sequence, sphere_asset


def _pair(rng, frames=30):
    t = clean_sequence(rng, frames)
    return collate([(t, t)], [sphere_asset()])


def test_the_reconstruction_terms_vanish_on_the_truth_and_grow_with_the_error():
    b = _pair(np.random.default_rng(0))
    hand = HandModel(n_points=128)
    cfg = PIOMLossConfig()
    _, same = piom_loss(b.target, b.target, b.mask, b.object_points, b.sdfs, hand, cfg)
    assert same["object_points"] == same["hand_points"] == same["joint_angles"] == 0.0
    moved = replace(b.target, object_t=b.target.object_t + torch.tensor([0.01, 0.0, 0.0]),
                    joints=b.target.joints + 0.1)  # fmt: skip
    _, off = piom_loss(moved, b.target, b.mask, b.object_points, b.sdfs, hand, cfg)
    assert off["object_points"] == pytest.approx(0.01, rel=1e-4)  # every point 1 cm off
    assert off["joint_angles"] == pytest.approx(45 * 0.01, rel=1e-4)  # squared norm of 45 × 0.1 rad
    assert off["hand_points"] > 0.0


def test_a_masked_frame_does_not_count():
    b = _pair(np.random.default_rng(1))
    hand = HandModel(n_points=128)
    t = b.target.object_t.clone()
    t[0, 5] += 1.0  # a metre off, in one frame
    mask = b.mask.clone()
    mask[0, 5] = False
    _, terms = piom_loss(replace(b.target, object_t=t), b.target, mask, b.object_points, b.sdfs, hand,
                         PIOMLossConfig())  # fmt: skip
    assert terms["object_points"] == 0.0


def test_smoothness_penalises_reversals_not_steady_motion():
    n = 20
    R = torch.eye(3).expand(1, n, 3, 3)
    m = torch.ones(1, n, dtype=torch.bool)
    steady = torch.linspace(0, 0.2, n)[None, :, None] * torch.tensor([1.0, 0.0, 0.0])
    assert float(smoothness(steady, R, m, 1e-3)) == 0.0
    zigzag = steady.clone()
    zigzag[0, 1::2, 1] += 0.02  # sideways back and forth, 2 cm
    assert float(smoothness(zigzag, R, m, 1e-3)) > 0.5
    still = 1e-5 * torch.randn(1, n, 3)  # noise on a resting object: speeds far under eps
    assert float(smoothness(still, R, m, 1e-3)) < 1e-3
    turn = torch.as_tensor(Rotation.from_rotvec(np.outer((-1.0) ** np.arange(n), [0, 0, 0.2])).as_matrix(),
                           dtype=torch.float32)[None]  # fmt: skip
    assert float(smoothness(torch.zeros(1, n, 3), turn, m, 1e-3)) > 0.0  # rotation flipping back and forth


def test_penetration_is_the_depth_inside_the_object():
    b = _pair(np.random.default_rng(2))
    hand = HandModel(n_points=128)
    pts = hand_points(hand, b.target)
    depth = penetration_depths(pts, b.target, b.sdfs)
    local = pts - b.target.object_t[:, :, None]
    expected = torch.relu(RADIUS - local.norm(dim=-1))
    assert torch.allclose(depth, expected, atol=1e-6)


def test_perturbation_sizes_are_the_configured_ones():
    rng = np.random.default_rng(3)
    cfg = PIOMPerturbConfig(drift_m=0.0, bias_m=0.0, bias_rad=0.0, drift_rad=0.0, joint_bias_rad=0.0,
                            invalid_fraction=(0.0, 0.0), scale=(1.0, 1.0))  # fmt: skip
    t = clean_sequence(rng, 400)
    p = perturb(t, cfg, rng)
    assert np.std(p.wrist_t - t.wrist_t) == pytest.approx(cfg.wrist_noise_m, rel=0.1)
    assert np.std(p.joints - t.joints) == pytest.approx(cfg.joint_noise_rad, rel=0.1)
    ang = Rotation.from_matrix(p.object_R @ np.swapaxes(t.object_R, 1, 2)).magnitude()
    assert np.sqrt(np.mean(ang**2) / 3) == pytest.approx(cfg.object_noise_rad, rel=0.1)


def test_invalid_frames_hold_the_last_valid_estimate():
    t = clean_sequence(np.random.default_rng(4), 10)
    v = np.array([1, 1, 0, 0, 1, 0, 1, 1, 1, 0], bool)
    held = hold_invalid(replace(t, hand_valid=v))
    assert np.array_equal(held.wrist_t[[2, 3]], t.wrist_t[[1, 1]])
    assert np.array_equal(held.wrist_t[9], t.wrist_t[8])
    assert np.array_equal(held.object_t, t.object_t)  # the object stayed valid


def test_measured_perturbation_recovers_what_was_applied():
    rng = np.random.default_rng(5)
    cfg = PIOMPerturbConfig(wrist_noise_m=0.004, object_noise_m=0.002, joint_noise_rad=0.1, joint_bias_rad=0.05,
                            drift_m=0.0, bias_m=0.0, invalid_fraction=(0.0, 0.0), scale=(1.0, 1.0))  # fmt: skip
    pairs = []
    for _ in range(12):
        t = clean_sequence(rng, 120)
        pairs.append((perturb(t, cfg, rng), t))
    got, raw = measure_perturbation(pairs, PIOMPerturbConfig())
    assert raw["pairs"] == 12
    # the moving-average split keeps most of white noise in the fast part
    assert got.wrist_noise_m == pytest.approx(0.004, rel=0.25)
    assert got.joint_noise_rad == pytest.approx(0.1, rel=0.25)
    assert got.joint_bias_rad == pytest.approx(0.05, rel=0.35)


def test_a_pair_seen_in_too_few_frames_does_not_make_a_size_nan():
    # a parse that saw the object in 12 of 60 frames has no frames left inside the moving average's
    # margins: it is skipped (its noise's std was NaN, and the median of the sizes with it)
    rng = np.random.default_rng(16)
    cfg = PIOMPerturbConfig(wrist_noise_m=0.004, invalid_fraction=(0.0, 0.0), scale=(1.0, 1.0))
    pairs = []
    for k in range(3):
        t = clean_sequence(rng, 60)
        p = perturb(t, cfg, rng)
        if k == 0:
            p = replace(p, object_valid=np.arange(60) < 12)
        pairs.append((p, t))
    got, raw = measure_perturbation(pairs, PIOMPerturbConfig())
    assert raw["pairs"] == 2
    assert all(np.isfinite(v) for v in got.model_dump().values() if isinstance(v, float))


def test_augmentation_moves_hand_and_object_together():
    rng = np.random.default_rng(6)
    t = clean_sequence(rng, 40)
    src, tgt = augment(t, t, PIOMAugmentConfig(), rng, 120)
    assert 28 <= tgt.frames <= 52  # resampled ×0.7-1.3
    # the hand's pose relative to the object is scaled by the same factor, not rotated or moved
    rel0 = np.linalg.norm(t.wrist_t[0] - t.object_t[0])
    rel1 = np.linalg.norm(tgt.wrist_t[0] - tgt.object_t[0])
    assert rel1 / rel0 == pytest.approx(tgt.hand_scale, rel=1e-6)
    assert tgt.hand_scale == tgt.object_scale
    assert np.allclose(src.wrist_t, tgt.wrist_t)  # one draw for both
    assert np.allclose(np.einsum("tij,tkj->tik", tgt.wrist_R, tgt.wrist_R), np.eye(3), atol=1e-9)


def test_a_long_sequence_is_cut_to_the_longest_training_window():
    rng = np.random.default_rng(7)
    t = clean_sequence(rng, 150)
    _, tgt = augment(t, t, PIOMAugmentConfig(time_scale=(1.0, 1.0)), rng, 120)
    assert tgt.frames == 120


def test_the_learning_rate_warms_up_then_decays_to_its_floor():
    from gen2real.piom.configuration import PIOMTrainConfig
    from gen2real.piom.train import lr_factor

    tc = PIOMTrainConfig(warmup_fraction=0.1, min_lr_fraction=0.05)
    f = [lr_factor(s, 100, tc) for s in range(100)]
    assert f[0] < f[5] < f[9] == 1.0 and max(f) == 1.0  # linear warm-up over 10 steps
    assert all(a >= b for a, b in itertools.pairwise(f[9:]))  # then never rises
    assert abs(lr_factor(100, 100, tc) - 0.05) < 1e-9
    assert lr_factor(50, 100, PIOMTrainConfig(schedule="constant")) == 1.0


def test_rotation_noise_is_measured_apart_from_a_constant_offset():
    """A can tracked at another of its equivalent rotations (a constant offset of half a turn about
    its axis) has a large geodesic error but no noise: the measurement gives the noise applied."""
    rng = np.random.default_rng(11)
    t = clean_sequence(rng, 200)
    flip = Rotation.from_rotvec([0.0, 0.0, np.pi]).as_matrix()
    noise = Rotation.from_rotvec(rng.normal(0.0, 0.03, (200, 3))).as_matrix()
    parsed = noise @ t.object_R @ flip
    assert rotation_noise(parsed, t.object_R) == pytest.approx(0.03, rel=0.2)
    assert rotation_noise(t.object_R @ flip, t.object_R) == pytest.approx(0.0, abs=1e-6)


def test_a_symmetric_objects_target_is_the_equivalent_pose_nearest_the_parse():
    """A ball parsed at another rotation and off its centre: the target keeps the true surface
    (the centre) but takes the parsed rotation, which nothing the network sees can tell apart.
    A frame whose correction does not reach the true surface keeps its true pose."""
    rng = np.random.default_rng(12)
    t = clean_sequence(rng, 30)
    asset = sphere_asset()
    turn = Rotation.random(30, random_state=3).as_matrix()
    shift = np.zeros((30, 3))
    shift[:, 0] = 0.002
    shift[20:, 0] = 0.05
    parsed = replace(t, object_R=turn @ t.object_R, object_t=t.object_t + shift)
    got, ok = equivalent_target(parsed, t, asset)
    assert ok.all()
    assert np.allclose(got.object_R, parsed.object_R, atol=0.02)  # the parse's rotation
    assert np.allclose(got.object_t, t.object_t, atol=0.001)  # the true centre
    assert np.array_equal(got.wrist_t, t.wrist_t) and np.array_equal(got.joints, t.joints)  # the hand as it was
    # without a correction step a surface 5 cm off is not the true one: those frames stay the truth
    got, ok = equivalent_target(parsed, t, asset, iterations=0)
    assert ok[:20].all() and not ok[20:].any()
    assert np.array_equal(got.object_R[20:], t.object_R[20:]) and np.array_equal(got.object_t[20:], t.object_t[20:])


def test_a_perturbation_scaled_to_zero_leaves_the_sequence_and_a_fixed_factor_draws_nothing():
    rng = np.random.default_rng(13)
    t = clean_sequence(rng, 40)
    still = perturb(t, PIOMPerturbConfig(scale=(0.0, 0.0), invalid_fraction=(0.0, 0.0)), np.random.default_rng(1))
    assert np.allclose(still.wrist_t, t.wrist_t) and np.allclose(still.joints, t.joints)
    assert np.allclose(still.object_R, t.object_R, atol=1e-9)
    # a fixed factor draws nothing: the same stream, and a factor of 2 doubles the same noise
    a = perturb(t, PIOMPerturbConfig(scale=(1.0, 1.0), invalid_fraction=(0.0, 0.0)), np.random.default_rng(2))
    b = perturb(t, PIOMPerturbConfig(scale=(2.0, 2.0), invalid_fraction=(0.0, 0.0)), np.random.default_rng(2))
    assert np.allclose(b.wrist_t - t.wrist_t, 2.0 * (a.wrist_t - t.wrist_t))
    # a range: sequences of every quality
    errs = [
        np.linalg.norm(perturb(t, PIOMPerturbConfig(scale=(0.0, 2.0)), np.random.default_rng(k)).wrist_t - t.wrist_t,
                       axis=-1).mean()
        for k in range(20)
    ]  # fmt: skip
    assert min(errs) < 0.25 * max(errs)


def test_a_reversed_parse_is_left_out_of_fine_tuning():
    rng = np.random.default_rng(14)
    t = clean_sequence(rng, 30)
    half_turn = Rotation.from_rotvec([0.0, 0.0, np.pi]).as_matrix()
    reversed_ = replace(t, wrist_R=t.wrist_R @ half_turn)
    slightly = replace(t, wrist_R=t.wrist_R @ Rotation.from_rotvec([0.0, 0.1, 0.0]).as_matrix())
    assert wrist_rotation_error_deg(reversed_, t) == pytest.approx(180.0, abs=1e-6)
    pairs = [
        Pair("sphere", t, reversed_, "reversed"),
        Pair("sphere", t, slightly, "fine"),
        Pair("sphere", t, None, "clean"),
    ]
    kept, dropped = usable_pairs(pairs, 90.0)
    assert [p.name for p in kept] == ["fine", "clean"] and dropped == ["reversed"]
    assert len(usable_pairs(pairs, 180.0)[0]) == 3  # the default keeps every pair


def test_a_parse_that_lost_the_object_is_left_out_of_fine_tuning():
    rng = np.random.default_rng(15)
    t = clean_sequence(rng, 30)
    asset = sphere_asset()
    # the tracker followed something 30 cm away in the frames it marked valid; the rest held still
    lost = replace(t, object_t=t.object_t + np.array([0.3, 0.0, 0.0]), object_valid=np.arange(30) < 10)
    near = replace(t, object_t=t.object_t + np.array([0.0, 0.01, 0.0]))
    assert object_error_m(lost, t, asset.points) == pytest.approx(0.3, rel=1e-6)
    assert object_error_m(near, t, asset.points) == pytest.approx(0.01, rel=1e-6)
    pairs = [Pair("sphere", t, lost, "lost"), Pair("sphere", t, near, "near"), Pair("sphere", t, None, "clean")]
    kept, dropped = usable_pairs(pairs, 180.0, 0.05, {"sphere": asset})
    assert [p.name for p in kept] == ["near", "clean"] and dropped == ["lost"]
    with pytest.raises(ValueError, match="assets"):
        usable_pairs(pairs, 180.0, 0.05)


QUIET = PIOMPerturbConfig(wrist_noise_m=0.0, wrist_noise_rad=0.0, object_noise_m=0.0, object_noise_rad=0.0,
                          drift_m=0.0, drift_rad=0.0, bias_m=0.0, bias_rad=0.0, joint_noise_rad=0.0,
                          joint_bias_rad=0.0, invalid_fraction=(0.0, 0.0), scale=(1.0, 1.0))  # fmt: skip


def test_a_curled_finger_flexes_toward_the_palm_within_its_limits_and_the_rest_stay():
    from gen2real.hand.limits import JointLimits
    from gen2real.hand.topology import FINGERS

    t = clean_sequence(np.random.default_rng(11), 30)
    curled = curl_fingers(t.joints, {"index": 1.2, "little": 9.0}, np.random.default_rng(0))
    extra = flexion(curled) - flexion(t.joints)  # (T, 15)
    index = [j - 1 for j in FINGERS["index"][0]]
    assert extra[:, index].sum(1) == pytest.approx(np.full(30, 1.2))  # the whole curl, shared among its joints
    assert (extra[:, index] >= 0).all()
    others = [j - 1 for f in ("thumb", "middle", "ring") for j in FINGERS[f][0]]
    assert np.abs(curled.reshape(30, 15, 3)[:, others] - t.joints.reshape(30, 15, 3)[:, others]).max() == 0.0
    # 9 rad is more than the little finger can flex: each joint stops at its limit
    little = [j - 1 for j in FINGERS["little"][0]]
    hi = JointLimits(torch.float64).hi.numpy()[little, 1]
    assert (flexion(curled)[:, little] <= np.maximum(hi, flexion(t.joints)[:, little]) + 1e-9).all()
    assert extra[:, little].sum(1).max() < 9.0


def test_the_finger_curl_is_drawn_at_its_chance_and_measured_back():
    rng = np.random.default_rng(12)
    cfg = QUIET.model_copy(update={"finger_curl_probability": 0.3, "finger_curl_rad": (0.8, 1.6)})
    pairs = []
    for _ in range(40):
        t = clean_sequence(rng, 40)
        pairs.append((perturb(t, cfg, rng), t))
    got, raw = measure_perturbation(pairs, PIOMPerturbConfig())
    assert raw["fingers"] == 200
    assert got.finger_curl_probability == pytest.approx(0.3, abs=0.08)
    lo, hi = got.finger_curl_rad
    assert 0.8 - 1e-9 <= lo < 0.95 and 1.45 < hi <= 1.6 + 1e-9
    # none asked, none drawn: the joints are untouched and the random stream is the one of before
    plain = perturb(pairs[0][1], QUIET, np.random.default_rng(3))
    assert np.array_equal(plain.joints, pairs[0][1].joints)
    assert measure_perturbation([(plain, pairs[0][1])], PIOMPerturbConfig())[0].finger_curl_probability == 0.0
