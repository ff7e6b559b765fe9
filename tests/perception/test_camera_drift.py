"""A planted camera drift is removed by the align stage (KISS-ICP + GICP on the background)."""

from __future__ import annotations

import numpy as np

from gen2real.config.schema import AlignConfig, DepthAlignConfig, MonoSimConfig, ObjectParseConfig
from gen2real.depth.align import align_depth
from gen2real.depth.mono_sim import emulate_network_depth
from gen2real.perception.align import align_interaction
from gen2real.perception.object_track import ObjectTracker, sample_model
from gen2real.perception.quality import add_s
from gen2real.trajectory import HandTrajectory
from tests.perception.conftest import render


def _world_error(drift_m: float, drift_deg: float, network_depth: bool) -> tuple[float, float, float]:
    """(ADD-S after alignment, ADD-S without removing the camera motion, camera error) in metres."""
    c = render(8, lift=0.05, drift_m=drift_m, drift_deg=drift_deg, hand=False)
    depth = c.depth
    if network_depth:  # the depth stage's path: an emulated network's relative depth, made metric
        rel, _ = emulate_network_depth(c.depth, MonoSimConfig(flicker=0.01), seed=0)
        depth, _ = align_depth(rel, c.depth[0], DepthAlignConfig(), seed=0, K=c.K)
    track = ObjectTracker(*c.mesh, c.K, ObjectParseConfig(), seed=0).track(c.rgb, depth, fps=c.fps)
    n = len(c.rgb)
    z3, z45 = np.zeros((n, 3)), np.zeros((n, 45))
    far = np.array([0.0, 0.0, 0.5])  # no hand in this clip: an invalid placeholder track
    hand = HandTrajectory(z3, z3 + far, z45, np.zeros((n, 21, 3)) + far, c.fps, "camera", valid=np.zeros(n, bool))
    al = align_interaction(c.rgb, depth, c.K, c.T_world_camera[0], hand, track.trajectory, c.mesh, AlignConfig(),
                           seed=0)  # fmt: skip
    pts, _ = sample_model(*c.mesh, 1000, 0)
    err = np.mean([add_s(pts, a, b) for a, b in zip(al.object.T_object, c.T_world_object, strict=True)])
    raw = c.T_world_camera[0] @ track.trajectory.T_object
    err_raw = np.mean([add_s(pts, a, b) for a, b in zip(raw, c.T_world_object, strict=True)])
    G = np.linalg.inv(c.T_world_camera[0]) @ c.T_world_camera
    cam = np.linalg.norm(al.camera.T_cam0_cam[:, :3, 3] - G[:, :3, 3], axis=1).mean()
    return err, err_raw, cam


def _check(off: float, on: float, on_raw: float, cam: float) -> None:
    msg = f"drift on {on * 1000:.2f} mm vs off {off * 1000:.2f} mm (camera error {cam * 1000:.2f} mm)"
    assert on_raw > 1.4 * off, msg  # the drift matters: uncorrected, the object is off in the world
    assert on <= 1.2 * off, msg


def test_planted_camera_drift_is_removed_through_the_depth_stage():
    """The default defect (1 cm, 1°), depth from the emulated network made metric by the depth
    stage (global alignment, then the motion-aware per-frame fit): measured 1.95 mm ADD-S vs
    2.00 mm without drift (4.04 mm uncorrected), camera error 1.8 mm."""
    off, _, _ = _world_error(0.0, 0.0, network_depth=True)
    _check(off, *_world_error(0.01, 1.0, network_depth=True))


def test_large_camera_drift_is_removed_on_metric_depth():
    """2 cm and 2° on the rendered depth: measured 0.55 mm vs 0.57 mm ADD-S (6.3 mm uncorrected), camera
    error 0.75 mm."""
    off, _, _ = _world_error(0.0, 0.0, network_depth=False)
    on, on_raw, cam = _world_error(0.02, 2.0, network_depth=False)
    _check(off, on, on_raw, cam)
    assert on_raw > 5 * off and cam < 0.001
