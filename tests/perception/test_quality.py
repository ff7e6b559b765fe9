"""The perception quality metrics on cases with known answers."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gen2real.perception.quality import add_s, frechet, perception_quality

pytestmark = pytest.mark.smoke


def _poses(p: np.ndarray, R: np.ndarray | None = None) -> np.ndarray:
    T = np.repeat(np.eye(4)[None], len(p), 0)
    T[:, :3, 3] = p
    if R is not None:
        T[:, :3, :3] = R
    return T


def test_frechet_of_a_shifted_path_is_the_shift_and_ignores_speed():
    t = np.linspace(0, 1, 20)
    a = np.stack([t, np.sin(3 * t), 0 * t], 1)
    assert frechet(a, a) == 0.0
    assert frechet(a, a + np.array([0, 0, 0.01])) == pytest.approx(0.01)
    assert frechet(a, a[np.r_[0:10, 9, 9, 9, 10:20]]) == 0.0  # the same path with a pause


def test_add_s_is_blind_to_a_symmetry_and_measures_a_shift():
    ring = np.stack([np.cos(a := np.linspace(0, 2 * np.pi, 360, endpoint=False)), np.sin(a), 0 * a], 1) * 0.05
    turned = np.eye(4)
    turned[:3, :3] = Rotation.from_euler("z", 7, degrees=True).as_matrix()  # a multiple of the 1° sampling
    assert add_s(ring, turned, np.eye(4)) < 1e-9
    shifted = np.eye(4)
    shifted[2, 3] = 0.004
    assert add_s(ring, shifted, np.eye(4)) == pytest.approx(0.004)


def test_metrics_in_millimetres_over_valid_frames_and_the_camera_error():
    rng = np.random.default_rng(0)
    n = 12
    gk = rng.normal(0, 0.05, (n, 21, 3)) + np.linspace(0, 0.1, n)[:, None, None]
    kp = gk + np.array([0.005, 0, 0])  # every keypoint 5 mm off: world 5 mm, root-relative 0
    kp[3] += 1.0  # a wild frame, marked invalid
    valid = np.ones(n, bool)
    valid[3] = False
    path = np.stack([np.linspace(0, 0.2, n), np.zeros(n), np.full(n, 0.1)], 1)
    model = rng.normal(0, 0.03, (500, 3))
    cam_true = _poses(np.zeros((n, 3)) + np.array([0.5, 0.0, 0.6]))
    cam_est = cam_true.copy()
    cam_est[:, :3, 3] += [0.0, 0.003, 0.0]
    cam_est[-1, :3, :3] = Rotation.from_euler("x", 2, degrees=True).as_matrix()
    q = perception_quality(kp, valid, _poses(path + np.array([0, 0, 0.002])), np.ones(n, bool), gk, _poses(path), model,
                           cam_est, cam_true)  # fmt: skip
    assert q["mpjpe_world_mm"] == pytest.approx(5.0) and q["mpjpe_root_relative_mm"] == pytest.approx(0.0, abs=1e-9)
    assert q["fingertip_error_mm"] == pytest.approx(5.0) and q["wrist_error_mm"] == pytest.approx(5.0)
    assert q["object_translation_error_mm"] == pytest.approx(2.0) and q["fd_object_mm"] == pytest.approx(2.0)
    assert 0 < q["add_s_mm"] <= 2.0 + 1e-9
    assert q["jerk_hand_mm"] == pytest.approx(0.0, abs=1e-9)  # a constant offset has no jerk (frame 3 excluded)
    assert q["jerk_object_mm"] == pytest.approx(0.0, abs=1e-9)
    assert q["hand_valid_fraction"] == pytest.approx(11 / 12) and q["object_valid_fraction"] == 1.0
    assert q["camera_error_mm"] == pytest.approx(3.0) and q["camera_error_deg_max"] == pytest.approx(2.0)
    assert q["camera_error_deg"] == pytest.approx(2.0 / n)
    assert len(q["per_frame"]["mpjpe_mm"]) == n and q["per_frame"]["mpjpe_mm"][3] > 1000
    path_err = np.subtract(q["per_frame"]["object_centroid"], q["per_frame"]["gt_object_centroid"])
    assert np.allclose(path_err, [0, 0, 0.002])
    assert "camera_error_mm" not in perception_quality(kp, valid, _poses(path), np.ones(n, bool), gk, _poses(path),
                                                       model)  # fmt: skip


def test_a_spin_about_a_symmetry_axis_off_the_origin_moves_no_metric():
    """A can whose mesh origin is 3 cm off its axis, parsed spun 90° about the axis: ADD-S, the
    centroid's translation and FD are 0, though the origin itself moved."""
    a = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    h = np.linspace(0, 0.1, 11)
    ring = np.stack([np.cos(a) * 0.03, np.sin(a) * 0.03], 1)
    can = np.concatenate([np.c_[ring + np.array([0.03, 0.0]), np.full(len(a), z)] for z in h])
    axis = np.array([0.03, 0.0, 0.0])
    R = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    spun = np.eye(4)
    spun[:3, :3], spun[:3, 3] = R, axis - R @ axis  # the same can, turned about its own axis
    n = 5
    T_true, T_est = np.repeat(np.eye(4)[None], n, 0), np.repeat(spun[None], n, 0)
    kp = np.zeros((n, 21, 3))
    q = perception_quality(kp, np.ones(n, bool), T_est, np.ones(n, bool), kp, T_true, can)
    assert np.linalg.norm(spun[:3, 3]) > 0.04  # the origin moved 4 cm
    assert q["add_s_mm"] < 1e-6 and q["object_translation_error_mm"] < 1e-6 and q["fd_object_mm"] < 1e-6
