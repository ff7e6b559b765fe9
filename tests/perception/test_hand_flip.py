"""The hand fit's flip check: a hand fitted back to front is turned the right way round, and a
hand fitted right is left alone."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from gen2real.config.schema import HandParseConfig
from gen2real.hand import JointLimits
from gen2real.perception.hand_fit import HandFitter, _Frame

pytestmark = pytest.mark.smoke

K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])


def _degrees(a: torch.Tensor, b: torch.Tensor) -> float:
    rel = Rotation.from_rotvec(a.double().numpy()).inv() * Rotation.from_rotvec(b.double().numpy())
    return float(np.degrees(rel.magnitude()))


@pytest.fixture(scope="module")
def case():
    """A curled hand, back to the camera, seen as the skin points that face the camera."""
    torch.set_num_threads(1)
    fitter = HandFitter(K, HandParseConfig(points=150, flip_iterations=200), seed=0, dtype=torch.float64)
    x, z = np.array([0.0, -1.0, 0.0]), np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)
    orient = torch.tensor(Rotation.from_matrix(np.stack([x, np.cross(z, x), z], axis=1)).as_rotvec())
    transl = torch.tensor([0.0, 0.05, 0.45], dtype=torch.float64)
    local = fitter.limits.to_local(JointLimits(dtype=torch.float64).flexion_pose(0.35))
    with torch.no_grad():
        out = fitter._posed(orient[None], transl[None], local[None], torch.ones(1, dtype=torch.float64))[0]
        skin = out.points[0]
        facing = ((fitter.model.skin_normals(out)[0] * skin).sum(-1) < 0).numpy()
    full = np.ones((240, 320), bool)
    return fitter, _Frame(skin.numpy()[facing], full, full, K, torch.float64), (orient, transl, local)


def test_the_starts_are_the_hand_and_its_half_turns_about_the_hand_axes_through_its_centroid(case):
    fitter, _, truth = case
    orient, transl, local = fitter._turned(truth, 1.0)
    one = torch.ones(1, dtype=torch.float64)
    with torch.no_grad():
        centre = fitter._posed(truth[0][None], truth[1][None], truth[2][None], one)[0].points[0].mean(0)
        for k, axis in enumerate(np.vstack([np.zeros(3), np.eye(3)])):
            rel = Rotation.from_rotvec(truth[0].numpy()).inv() * Rotation.from_rotvec(orient[k].numpy())
            assert np.allclose(np.abs(rel.as_rotvec()), np.pi * axis, atol=1e-9)  # 180° about the hand's own axis
            turned = fitter._posed(orient[k : k + 1], transl[k : k + 1], local[k : k + 1], one)[0].points[0]
            assert torch.allclose(turned.mean(0), centre, atol=1e-9)  # about the skin's centroid
    assert torch.equal(local[1], truth[2])  # the joint angles kept
    assert torch.allclose(orient[0], truth[0]) and torch.allclose(transl[0], truth[1])  # and the hand as it is


@pytest.mark.parametrize("axis", [0, 2], ids=["palm-for-back", "fingers-for-wrist"])
def test_a_hand_fitted_back_to_front_is_turned_round(case, axis):
    fitter, frame, truth = case
    one = torch.ones(1, dtype=torch.float64)
    o, t, loc = (v[1 + axis : 2 + axis].clone() for v in fitter._turned(truth, 1.0))
    fitter._optimize(frame, o, t, loc, one, 200)  # settle the wrong way round: a local minimum
    wrong = (o[0], t[0], loc[0])
    assert _degrees(truth[0], wrong[0]) > 150
    assert fitter._data_loss(frame, wrong, 1.0) > 20 * fitter._data_loss(frame, truth, 1.0)
    flipped = fitter._flip(frame, wrong, 1.0)
    assert flipped is not None
    state, residual = flipped
    assert _degrees(truth[0], state[0]) < 5
    assert residual < 2e-3  # m, mean observed-to-skin


def test_a_hand_fitted_right_is_kept(case):
    fitter, frame, truth = case
    assert fitter._flip(frame, truth, 1.0) is None


def test_the_backward_pass_carries_a_flip_to_the_frames_before_it(case):
    """A back-to-front forward fit just before a flip turns ~180 degrees to its successor's: the
    backward fit replaces it even where the wrong fit explains that frame a little better; a forward
    fit that turns as a wrist can is kept unless the backward one explains the frame better."""
    from gen2real.perception.hand_fit import prefer_backward, turn_degrees

    fitter, _, truth = case
    wrong = fitter._turned(truth, 1.0)[0][1]  # the hand turned palm for back
    per_frame = HandParseConfig().max_wrist_turn_deg_s / 15.0  # at 15 fps
    assert turn_degrees(wrong, truth[0]) == pytest.approx(180.0, abs=1e-6)
    assert turn_degrees(truth[0], truth[0]) == pytest.approx(0.0, abs=1e-6)
    assert prefer_backward(1.1, 1.0, turn_degrees(wrong, truth[0]), per_frame)  # the flip carried back
    assert not prefer_backward(1.1, 1.0, 10.0, per_frame)  # a plausible turn: the better fit stays
    assert prefer_backward(0.9, 1.0, 10.0, per_frame)
