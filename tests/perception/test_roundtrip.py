"""Round trip on clean renders: a rendered known pose is recovered."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from gen2real.config.schema import HandParseConfig, ObjectParseConfig
from gen2real.perception.hand_fit import HandFitter
from gen2real.perception.object_track import ObjectTracker
from tests.perception.conftest import to_camera


def test_object_pose_recovered_within_1cm_5deg(clean_clip):
    c = clean_clip
    track = ObjectTracker(*c.mesh, c.K, ObjectParseConfig(), seed=0).track(c.rgb, c.depth, fps=c.fps)
    assert track.trajectory.valid.all(), track.method
    for i in range(len(c.rgb)):
        true = to_camera(c.T_world_camera[i], c.T_world_object[i])
        est = track.trajectory.T_object[i]
        assert np.linalg.norm(est[:3, 3] - true[:3, 3]) < 0.01
        assert np.degrees(Rotation.from_matrix(est[:3, :3].T @ true[:3, :3]).magnitude()) < 5.0
    assert track.method[0] == "global" and set(track.method[1:]) <= {"icp", "reregistered"}


def test_hand_fingertips_recovered_within_15mm(demo_clip):
    """The demonstrator's hand (approach and grasp, no defects, rendered depth): the fitted
    fingertips within 1.5 cm of the rendered ones (mean of the five) in the median frame and in
    70 % of the frames or more; measured 1.5-12 mm once the hand is in full view, ~31 mm in the
    first frames where it enters the image."""
    c = demo_clip
    track = ObjectTracker(*c.mesh, c.K, ObjectParseConfig(), seed=0).track(c.rgb, c.depth, fps=c.fps)
    fit = HandFitter(c.K, HandParseConfig(), seed=0).fit(c.depth, [m.hand for m in track.masks],
                                                         [m.object for m in track.masks], fps=c.fps)  # fmt: skip
    assert fit.trajectory.valid.all() and (fit.trajectory.confidence > 0).all()
    tips, wrist = [], []
    for i in range(len(c.rgb)):
        T = np.linalg.inv(c.T_world_camera[i])
        true = c.keypoints[i] @ T[:3, :3].T + T[:3, 3]
        tips.append(np.linalg.norm(fit.trajectory.keypoints[i, 16:] - true[16:], axis=1))
        wrist.append(np.linalg.norm(fit.trajectory.keypoints[i, 0] - true[0]))
    per_frame = np.asarray(tips).mean(1)
    msg = f"mean fingertip error per frame (mm): {np.round(per_frame * 1000, 1)}"
    assert np.median(per_frame) < 0.015 and np.mean(per_frame < 0.015) >= 0.7, msg
    assert np.median(wrist) < 0.02, f"wrist errors (mm): {np.round(np.asarray(wrist) * 1000, 1)}"


def test_periodic_reinitialisation_runs_and_keeps_the_clean_fit(demo_clip, monkeypatch):
    """``reinit_every``: the initialisation runs again every that many tracked frames, and a
    re-initialised fit only replaces the tracked one where it explains the frame better, so the
    clean clip stays within the round trip's bound."""
    c = demo_clip
    track = ObjectTracker(*c.mesh, c.K, ObjectParseConfig(), seed=0).track(c.rgb, c.depth, fps=c.fps)
    calls = []
    original = HandFitter._initialise

    def counted(self, *args, **kwargs):
        calls.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(HandFitter, "_initialise", counted)
    cfg = HandParseConfig(reinit_every=4)
    fit = HandFitter(c.K, cfg, seed=0).fit(
        c.depth, [m.hand for m in track.masks], [m.object for m in track.masks], fps=c.fps
    )
    tracked = sum(m != "init" for m, ok in zip(fit.method, fit.trajectory.valid, strict=True) if ok)
    assert len(calls) >= 1 + tracked // 4, (len(calls), fit.method)
    tips = []
    for i in range(len(c.rgb)):
        T = np.linalg.inv(c.T_world_camera[i])
        true = c.keypoints[i] @ T[:3, :3].T + T[:3, 3]
        tips.append(np.linalg.norm(fit.trajectory.keypoints[i, 16:] - true[16:], axis=1).mean())
    assert np.median(tips) < 0.015, f"mean fingertip error per frame (mm): {np.round(np.asarray(tips) * 1000, 1)}"
