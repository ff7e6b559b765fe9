"""The human hand model: topology, kinematics, skin, limits, shape, optional MANO backend."""

import numpy as np
import pytest
import roma
import torch

from gen2real.errors import MissingResourceError
from gen2real.hand import (
    FINGERS,
    KEYPOINT_NAMES,
    OPENPOSE_TO_MANO,
    PARENTS,
    HandModel,
    HandShape,
    JointLimits,
    mano_to_openpose,
    openpose_to_mano,
)
from gen2real.hand.mano import ManoHand

pytestmark = pytest.mark.smoke


def test_topology_is_manos():
    assert len(PARENTS) == 16 and len(KEYPOINT_NAMES) == 21
    assert PARENTS[1:4] == (0, 1, 2) and PARENTS[13:16] == (0, 13, 14)
    assert KEYPOINT_NAMES[16:] == ("thumb_tip", "index_tip", "middle_tip", "ring_tip", "little_tip")
    assert sorted(OPENPOSE_TO_MANO) == list(range(21))


def test_openpose_conversion_round_trips_and_orders_thumb_first():
    kp = torch.arange(21 * 3, dtype=torch.float32).reshape(21, 3)
    op = mano_to_openpose(kp)
    assert torch.equal(openpose_to_mano(op), kp)
    # OpenPose 1-4 is the thumb root to tip = MANO 13, 14, 15, 16
    assert torch.equal(op[1:5], kp[[13, 14, 15, 16]])
    assert np.array_equal(openpose_to_mano(mano_to_openpose(kp.numpy())), kp.numpy())


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_batched_shapes_dtypes_and_gradients(dtype):
    m = HandModel(n_points=512, dtype=dtype)
    g, p, t = m.zeros((2, 7))
    p = (0.1 * torch.randn(2, 7, 45, dtype=dtype)).requires_grad_(True)
    out = m(g, p, t)
    assert out.joints.shape == (2, 7, 16, 3) and out.keypoints.shape == (2, 7, 21, 3)
    assert out.points.shape == (2, 7, 512, 3) and out.points.dtype == dtype
    out.keypoints[..., 16:, :].sum().backward()
    assert torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0


def test_gradient_is_finite_at_the_zero_pose():
    m = HandModel()
    g, p, t = m.zeros((3,))
    p.requires_grad_(True)
    g.requires_grad_(True)
    m(g, p, t).points.square().sum().backward()
    assert torch.isfinite(p.grad).all() and torch.isfinite(g.grad).all()


def test_bone_lengths_are_anthropometric_and_preserved_by_pose():
    m = HandModel(dtype=torch.float64)
    rest = m(*m.zeros())
    posed = m(
        torch.tensor([0.3, -0.2, 1.0], dtype=torch.float64),
        0.3 * torch.randn(45, dtype=torch.float64),
        torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64),
    )
    for finger, (chain, tip) in FINGERS.items():
        idx = [*chain, tip]
        lr = (rest.keypoints[idx[1:]] - rest.keypoints[idx[:-1]]).norm(dim=-1)
        lp = (posed.keypoints[idx[1:]] - posed.keypoints[idx[:-1]]).norm(dim=-1)
        assert torch.allclose(lr, lp, atol=1e-12), finger
        assert 0.055 < lr.sum() < 0.115, finger  # finger length root→tip
    hand_length = (rest.keypoints[18] - rest.joints[0]).norm()  # wrist to middle tip
    assert 0.17 < hand_length < 0.21  # adult hand length is about 19 cm


def test_global_pose_moves_the_whole_hand_rigidly():
    m = HandModel(dtype=torch.float64)
    pose = 0.2 * torch.randn(45, dtype=torch.float64)
    a = m(torch.zeros(3, dtype=torch.float64), pose, torch.zeros(3, dtype=torch.float64))
    go = torch.tensor([0.5, 1.0, -0.3], dtype=torch.float64)
    t = torch.tensor([0.2, -0.1, 0.4], dtype=torch.float64)
    b = m(go, pose, t)
    R = roma.rotvec_to_rotmat(go)
    assert torch.allclose(b.points, a.points @ R.T + t, atol=1e-12)


def test_skin_points_lie_on_the_capsules():
    m = HandModel(dtype=torch.float64)
    out = m(
        torch.zeros(3, dtype=torch.float64),
        0.4 * torch.rand(45, dtype=torch.float64),
        torch.zeros(3, dtype=torch.float64),
    )
    A, B = m.capsule_segments(out)
    P = out.points
    ab = B - A
    # distance of every point to every capsule axis; the nearest must equal some capsule's radius
    tt = (((P[:, None] - A[None]) * ab[None]).sum(-1) / (ab * ab).sum(-1)[None]).clamp(0, 1)
    d = (P[:, None] - (A[None] + tt[..., None] * ab[None])).norm(dim=-1) - m.capsule_radii[None]
    own = d[torch.arange(len(P)), m.point_capsule]
    assert own.abs().max() < 1e-9  # every point is on its own capsule's surface
    assert (d.min(dim=1).values > -2e-3).float().mean() > 0.9  # and on the outer skin, not buried


def test_shape_scales_bones():
    m = HandModel(dtype=torch.float64)
    g, p, t = m.zeros()
    base = m(g, p, t)
    big = m(g, p, t, HandShape(torch.tensor(1.1, dtype=torch.float64), torch.ones(5, dtype=torch.float64)))
    assert torch.allclose(big.keypoints, 1.1 * base.keypoints, atol=1e-12)
    fs = torch.tensor([1.0, 1.2, 1.0, 1.0, 1.0], dtype=torch.float64)
    long_index = m(g, p, t, HandShape(torch.tensor(1.0, dtype=torch.float64), fs))
    chain, tip = FINGERS["index"]
    lb = (base.keypoints[tip] - base.keypoints[chain[0]]).norm()
    li = (long_index.keypoints[tip] - long_index.keypoints[chain[0]]).norm()
    assert torch.isclose(li, 1.2 * lb)
    assert torch.allclose(long_index.keypoints[18], base.keypoints[18])  # middle finger untouched


def test_flexion_curls_toward_the_palm_within_limits():
    m, lim = HandModel(), JointLimits()
    for amount in (0.0, 0.5, 1.0):
        pose = lim.flexion_pose(amount)
        assert lim.penalty(pose) < 1e-10
    curled = m(torch.zeros(3), lim.flexion_pose(0.6), torch.zeros(3))
    assert (curled.keypoints[17:21, 2] < -0.03).all()  # fingertips below the palm (palm faces -z)


def test_limits_penalize_and_clamp():
    lim = JointLimits(dtype=torch.float64)
    bad = torch.zeros(45, dtype=torch.float64)
    local = lim.to_local(bad)
    local[1, 1] = -1.0  # index PIP bent backwards
    bad = lim.from_local(local)
    assert lim.penalty(bad) == pytest.approx(1.0)
    fixed = lim.clamp(bad)
    assert lim.penalty(fixed) < 1e-20
    x = torch.randn(45, dtype=torch.float64, requires_grad=True)
    lim.penalty(x).backward()
    assert torch.isfinite(x.grad).all()


def test_mano_backend_without_the_file_is_a_clear_error(tmp_path):
    with pytest.raises(MissingResourceError, match=r"MANO model file not found.*mano\.is\.tue\.mpg\.de"):
        ManoHand(tmp_path / "MANO_RIGHT.pkl")
