"""PIOM's model: identity at start, the ablations it builds, checkpoints and their errors, bad inputs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gen2real.errors import MissingResourceError
from gen2real.piom.configuration import PIOMConfig, PIOMModelConfig
from gen2real.piom.data import collate, perturb
from gen2real.piom.modeling import PIOM, from_6d, gaussian_smooth, smooth_poses, to_6d
from gen2real.piom.refine import RefineError, refine_with_model
from gen2real.piom.train import CheckpointError, load_checkpoint, save_checkpoint
from gen2real.trajectory import TrajectoryError
from tests.piom.synthetic import clean_sequence, sphere_asset

SMALL = PIOMModelConfig(dim=32, heads=4, temporal_layers=1, feedforward=32, hand_points=64, object_points=64,
                        hand_keypoints=8, object_keypoints=8, neighbours=8)  # fmt: skip


def _batch(rng, n=2, frames=24):
    cfg = PIOMConfig()
    asset = sphere_asset(SMALL.object_points, SMALL.object_keypoints)
    items = []
    for _ in range(n):
        t = clean_sequence(rng, frames)
        items.append((perturb(t, cfg.perturb, rng), t))
    return collate(items, [asset] * n)


def test_6d_round_trip_is_exact_for_rotations():
    from scipy.spatial.transform import Rotation

    R = torch.as_tensor(Rotation.random(50, random_state=0).as_matrix())
    assert torch.allclose(from_6d(to_6d(R)), R, atol=1e-12)


def test_an_untrained_model_returns_its_input_smoothed():
    # the heads start at zero: the parsed trajectory itself (smooth_frames=0), or its validity-weighted
    # smoothing, so training starts from "no harm"
    torch.manual_seed(0)
    b = _batch(np.random.default_rng(0))
    raw = PIOM(SMALL.model_copy(update={"smooth_frames": 0.0}))
    out = raw(b.source, b.valid, b.mask, b.object_points, b.object_centres)
    for name in ("wrist_t", "wrist_R", "joints", "object_t", "object_R"):
        assert torch.allclose(getattr(out, name), getattr(b.source, name), atol=1e-5), name
    out = PIOM(SMALL)(b.source, b.valid, b.mask, b.object_points, b.object_centres)
    want = smooth_poses(b.source, b.valid & b.mask[..., None], SMALL.smooth_frames)
    for name in ("wrist_t", "wrist_R", "joints", "object_t", "object_R"):
        assert torch.allclose(getattr(out, name), getattr(want, name), atol=1e-5), name
    assert not torch.allclose(out.wrist_t, b.source.wrist_t, atol=1e-4)


def test_smoothing_fills_an_unobserved_frame_from_its_neighbours_and_keeps_a_line():
    # a straight constant-speed path is kept, to its ends (a fitted line, not a mean);
    # a frame marked invalid holding a wrong value is replaced by its neighbours' values
    T = 12
    x = torch.linspace(0.0, 0.11, T)[None, :, None].repeat(1, 1, 3)
    w = torch.ones(1, T)
    assert torch.allclose(gaussian_smooth(x, w, 1.5), x, atol=1e-6)
    bad = x.clone()
    bad[0, 6] = 5.0
    w[0, 6] = 0.0
    out = gaussian_smooth(bad, w, 1.5)
    assert abs(float(out[0, 6, 0]) - float(x[0, 6, 0])) < 1e-6
    none = torch.zeros(1, T)  # no observed frame at all: every frame keeps its value
    assert torch.equal(gaussian_smooth(bad, none, 1.5), bad)


@pytest.mark.parametrize("update", [{"cross_attention": False}, {"pgca": False}])
def test_each_ablation_builds_a_smaller_model_that_runs(update):
    full, ablated = PIOM(SMALL), PIOM(SMALL.model_copy(update=update))
    assert sum(p.numel() for p in ablated.parameters()) < sum(p.numel() for p in full.parameters())
    b = _batch(np.random.default_rng(1))
    out = ablated(b.source, b.valid, b.mask, b.object_points, b.object_centres)
    assert out.wrist_t.shape == b.source.wrist_t.shape


def test_a_checkpoint_round_trips_and_refuses_another_model(tmp_path):
    torch.manual_seed(0)
    model = PIOM(SMALL)
    with torch.no_grad():
        model.head[1].weight.normal_(0.0, 0.01)  # not the identity any more
    path = tmp_path / "piom.pt"
    save_checkpoint(path, model, {"datasets": {"pretrain": "x"}})
    back = load_checkpoint(path, expect=SMALL)
    assert back.meta == {"datasets": {"pretrain": "x"}}
    for k, v in model.state_dict().items():
        assert torch.equal(v, back.state_dict()[k]), k
    with pytest.raises(CheckpointError, match=r"another piom.model config.*dim"):
        load_checkpoint(path, expect=SMALL.model_copy(update={"dim": 64}))


def test_a_checkpoint_with_wrong_shapes_names_the_tensor(tmp_path):
    model = PIOM(SMALL)
    path = tmp_path / "piom.pt"
    save_checkpoint(path, model, {})
    ck = torch.load(path, weights_only=True)
    ck["state_dict"]["pose_token.weight"] = torch.zeros(3, 3)
    torch.save(ck, path)
    with pytest.raises(CheckpointError, match=r"wrong shape: pose_token.weight \(3, 3\)"):
        load_checkpoint(path)


def test_a_missing_or_foreign_checkpoint_says_what_to_do(tmp_path):
    with pytest.raises(MissingResourceError, match=r"piom.weights: no PIOM checkpoint.*gen2real piom train"):
        load_checkpoint(tmp_path / "nope.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="not a readable PIOM checkpoint"):
        load_checkpoint(junk)
    torch.save({"something": 1}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not a PIOM checkpoint"):
        load_checkpoint(tmp_path / "other.pt")


def _trajectories(rng, frames=24):
    t = clean_sequence(rng, frames)
    return t.trajectories(15.0)


def test_a_trajectory_with_no_valid_frame_is_refused_with_the_counts():
    h, o = _trajectories(np.random.default_rng(2))
    from dataclasses import replace

    o = replace(o, valid=np.zeros(o.frames, bool), fitness=np.zeros(o.frames))
    with pytest.raises(RefineError, match="object in 0 of 24 frames"):
        refine_with_model(h, o, PIOM(SMALL), sphere_asset(SMALL.object_points, SMALL.object_keypoints))


def test_nan_poses_never_reach_the_model():
    h, _ = _trajectories(np.random.default_rng(3))
    bad = h.transl.copy()
    bad[5, 1] = np.nan
    with pytest.raises(TrajectoryError, match="non-finite values in transl"):
        type(h)(h.global_orient, bad, h.pose, h.keypoints, h.fps)


def test_an_object_the_model_never_saw_is_refined_all_the_same():
    # the model reads the object's points, not its name: any mesh works
    h, o = _trajectories(np.random.default_rng(4))
    asset = sphere_asset(SMALL.object_points, SMALL.object_keypoints, object_id="never_seen_object")
    rh, ro = refine_with_model(h, o, PIOM(SMALL), asset)
    assert rh.frames == h.frames and np.isfinite(rh.keypoints).all() and ro.valid.all()


def test_the_hand_neighbourhoods_are_the_rest_poses_and_follow_the_skin():
    # at rest, the fixed neighbourhoods are exactly a ball query's; moved rigidly, the same patches of
    # skin come along (a per-frame query on a moved hand would give the same points too)
    model = PIOM(SMALL)
    zeros = model.hand.zeros(())
    rest = model.hand(*zeros).points.detach()[None].float()
    centres = rest[:, model.hand_centres]
    fixed = model.tokens.grouped(rest[:, model.hand_groups] - centres[:, :, None])
    assert torch.allclose(fixed, model.tokens.local(rest, centres), atol=1e-6)
    R = from_6d(torch.tensor([[0.0, 1.0, 0.0, -1.0, 0.0, 0.0]]))[0]
    moved = rest @ R.T + 0.1
    assert torch.allclose((moved[:, model.hand_groups] - moved[:, model.hand_centres][:, :, None]),
                          (rest[:, model.hand_groups] - centres[:, :, None]) @ R.T, atol=1e-6)  # fmt: skip


@pytest.mark.parametrize("frame", ["world", "local"])
def test_the_wrist_residual_turns_about_the_axes_its_frame_names(frame):
    from scipy.spatial.transform import Rotation

    from gen2real.piom.modeling import POSE_OUTPUTS, PoseBatch, apply_residual

    cfg = PIOMModelConfig(wrist_rotation_frame=frame)
    R = torch.as_tensor(Rotation.from_euler("xyz", [0.3, -0.7, 1.1]).as_matrix(), dtype=torch.float32)
    z = torch.zeros((1, 1, 3))
    one = torch.ones(1)
    pose = PoseBatch(z, R[None, None], torch.zeros((1, 1, 45)), z, torch.eye(3)[None, None], one, one)
    turn = torch.as_tensor(Rotation.from_rotvec([0.2, 0.0, 0.0]).as_matrix(), dtype=torch.float32)
    out = torch.zeros((1, 1, POSE_OUTPUTS))
    out[..., 3:9] = to_6d(turn) - torch.tensor([1.0, 0.0, 0.0, 0.0, 1.0, 0.0])  # the residual about the identity
    got = apply_residual(pose, out, cfg).wrist_R[0, 0]
    want = R @ turn if frame == "local" else turn @ R  # about the hand's own x, or the world's
    assert torch.allclose(got, want, atol=1e-5) and not torch.allclose(got, turn @ R if frame == "local" else R @ turn)


def test_a_checkpoint_from_before_the_wrist_frame_setting_reads_as_world(tmp_path):
    torch.manual_seed(0)
    path = tmp_path / "old.pt"
    save_checkpoint(path, PIOM(SMALL), {})
    ck = torch.load(path, weights_only=True)
    del ck["model_config"]["wrist_rotation_frame"]  # as the checkpoints written before it
    torch.save(ck, path)
    assert load_checkpoint(path).cfg.wrist_rotation_frame == "world"
    with pytest.raises(CheckpointError, match="wrist_rotation_frame"):  # today's default config is local
        load_checkpoint(path, expect=SMALL.model_copy(update={"wrist_rotation_frame": "local"}))
