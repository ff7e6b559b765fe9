"""Depth: the emulated network's planted scale and shift are recovered; metrics; bad input."""

import numpy as np
import pytest

from gen2real.config import load_config
from gen2real.config.schema import DepthAlignConfig, MonoSimConfig
from gen2real.depth.align import DepthAlignmentError, align_depth, depth_metrics
from gen2real.depth.mono_sim import emulate_network_depth
from gen2real.depth.network import DepthNetwork
from gen2real.errors import MissingResourceError


def _scene_depth(T=6, h=60, w=80, seed=0):
    """A tilted table plane, a box on it, and a 'hand' blob moving in from frame 2."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:h, 0:w]
    base = 0.5 + 0.004 * v + 0.001 * u
    base[20:35, 30:45] -= 0.06  # the object
    frames = np.repeat(base[None], T, axis=0).astype(np.float32)
    for t in range(2, T):
        frames[t, 5 + 3 * t : 20 + 3 * t, 50:65] = 0.35 + 0.01 * rng.random()
    frames[:, :3, :] = 0.0  # nothing seen there
    return frames


def test_alignment_recovers_a_planted_scale_and_shift():
    truth = _scene_depth()
    cfg = MonoSimConfig(blur_px=0.0, noise=0.0, flicker=0.0, scale_range=(1.7, 1.7), shift_range=(-0.15, -0.15))
    rel, _planted = emulate_network_depth(truth, cfg, seed=3)
    depth, info = align_depth(rel, truth[0], DepthAlignConfig(), seed=0)
    assert info["scale"] == pytest.approx(1 / 1.7, rel=1e-3)
    assert info["shift"] == pytest.approx(0.15 / 1.7, abs=1e-3)
    assert depth_metrics(depth, truth)["abs_rel"] < 5e-3


def test_alignment_is_robust_to_noise_flicker_and_a_moving_hand():
    truth = _scene_depth(T=10)
    rel, _planted = emulate_network_depth(truth, MonoSimConfig(flicker=0.05), seed=1)
    depth, _info = align_depth(rel, truth[0], DepthAlignConfig(), seed=0)
    m = depth_metrics(depth, truth)
    assert m["abs_rel"] < 0.03 and m["delta_1_25"] > 0.97
    unrefined, _ = align_depth(rel, truth[0], DepthAlignConfig(per_frame=False), seed=0)
    assert depth_metrics(unrefined, truth)["abs_rel"] > m["abs_rel"]  # per-frame refinement removes flicker


def test_metrics_on_known_values():
    t = np.full((1, 2, 2), 2.0, dtype=np.float32)
    p = np.array([[[2.0, 2.2], [1.0, 0.0]]], dtype=np.float32)
    m = depth_metrics(p, t)
    assert m["pixels"] == 3
    assert m["abs_rel"] == pytest.approx((0 + 0.1 + 0.5) / 3)
    assert m["delta_1_25"] == pytest.approx(2 / 3)


def test_empty_reference_and_nan_are_clear_errors():
    truth = _scene_depth()
    with pytest.raises(DepthAlignmentError, match="empty"):
        align_depth(truth, np.zeros_like(truth[0]), DepthAlignConfig())
    bad = truth.copy()
    bad[1, 5, 5] = np.nan
    with pytest.raises(DepthAlignmentError, match="NaN"):
        align_depth(bad, truth[0], DepthAlignConfig())


def test_network_backend_without_weights_says_what_to_supply(tmp_path):
    with pytest.raises(MissingResourceError, match=r"depth\.weights_path"):
        DepthNetwork(None)
    with pytest.raises(MissingResourceError, match=r"config\.json missing"):
        DepthNetwork(str(tmp_path))


def test_default_depth_settings_are_the_documented_ones():
    cfg = load_config("default").depth
    assert cfg.backend == "mono-sim" and cfg.align.per_frame


def test_motion_aware_per_frame_alignment_keeps_a_drifting_camera_out_of_the_depth():
    """A rendered clip whose camera drifts 1 cm / 1°, through the emulated network (3 % scale
    flicker): the motion-aware fit recovers each frame's scale (the depth stays metric) and the
    camera's motion; the pixelwise fit, which assumes a static camera, bends the depth instead.
    Measured: median depth ratio within 0.11 % of 1 in every frame (pixelwise: 2.2 % off by the
    last frame), camera motion within 1.4 mm of the true one."""
    from tests.perception.conftest import render

    c = render(8, lift=0.05, drift_m=0.01, drift_deg=1.0, hand=False)
    rel, _ = emulate_network_depth(c.depth, MonoSimConfig(), seed=0)
    aware, info = align_depth(rel, c.depth[0], DepthAlignConfig(), seed=0, K=c.K)
    pixel, pinfo = align_depth(rel, c.depth[0], DepthAlignConfig(), seed=0)
    assert info["per_frame"] == "motion" and pinfo["per_frame"] == "pixel" and "T_cam0_cam" not in pinfo

    def worst_ratio(depth):
        return max(abs(np.median(depth[i][c.depth[i] > 0] / c.depth[i][c.depth[i] > 0]) - 1) for i in range(8))

    assert worst_ratio(aware) < 0.005 < worst_ratio(pixel)
    G = np.linalg.inv(c.T_world_camera[0]) @ c.T_world_camera
    M = np.asarray(info["T_cam0_cam"])
    err = np.linalg.norm(M[:, :3, 3] - G[:, :3, 3], axis=1)
    assert err.max() < 0.004 and err[-1] < 0.5 * np.linalg.norm(G[-1, :3, 3]), np.round(err * 1000, 2)
