"""Bad frames are flagged instead of producing wild poses; bad videos fail clearly."""

from __future__ import annotations

import numpy as np
import pytest

from gen2real.config.schema import HandParseConfig, ObjectParseConfig, ParseConfig
from gen2real.perception.hand_fit import HandFitter
from gen2real.perception.object_track import ObjectNotFoundError, ObjectTracker
from gen2real.perception.parse import parse_video
from tests.perception.conftest import render

FAST_HAND = HandParseConfig(init_candidates=12, refine_iterations=120, track_iterations=40)


def test_object_lost_frame_is_invalid_and_holds_the_last_pose():
    c = render(4, object_away=(2,), hand=False)
    track = ObjectTracker(*c.mesh, c.K, ObjectParseConfig(), seed=0).track(c.rgb, c.depth, fps=c.fps)
    assert track.trajectory.valid.tolist() == [True, True, False, True], track.method
    assert np.array_equal(track.trajectory.T_object[2], track.trajectory.T_object[1])  # held, not wild
    assert track.method[2] == "too_few_points"


def test_frame_without_hand_is_invalid():
    c = render(3, hand_away=(1,))
    track = ObjectTracker(*c.mesh, c.K, ObjectParseConfig(), seed=0).track(c.rgb, c.depth, fps=c.fps)
    assert not track.masks[1].hand.any()
    fit = HandFitter(c.K, FAST_HAND, seed=0).fit(c.depth, [m.hand for m in track.masks],
                                                 [m.object for m in track.masks], fps=c.fps)  # fmt: skip
    assert fit.trajectory.valid.tolist() == [True, False, True]
    assert fit.trajectory.confidence[1] == 0.0 and fit.method[1] == "no_hand"
    assert np.array_equal(fit.trajectory.keypoints[1], fit.trajectory.keypoints[0])


def test_video_whose_object_never_appears_fails_clearly():
    c = render(2, object_away=(0, 1), hand=False)  # the props are still there: they must not pass for a mug
    with pytest.raises(ObjectNotFoundError, match="never found"):
        ObjectTracker(*c.mesh, c.K, ObjectParseConfig(), seed=0).track(c.rgb, c.depth, fps=c.fps)


def test_empty_or_nan_depth_fails_clearly():
    c = render(2, hand=False)
    depth = c.depth.copy()
    depth[1] = 0.0
    with pytest.raises(ValueError, match="empty in frame"):
        parse_video(c.rgb, depth, c.K, c.mesh, ParseConfig(), fps=c.fps)
    depth = c.depth.copy()
    depth[0, 5, 5] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        parse_video(c.rgb, depth, c.K, c.mesh, ParseConfig(), fps=c.fps)
