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


def test_an_object_segmented_in_two_still_matches_its_outline_where_the_depth_agrees():
    import trimesh

    box = trimesh.creation.box((0.06, 0.06, 0.2))
    K = np.array([[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]])
    tr = ObjectTracker(box.vertices, box.faces, K, ObjectParseConfig(), seed=0)
    T = np.eye(4)
    T[:3, 3] = (0.0, 0.0, 0.6)
    shape = (240, 320)
    sil = tr.silhouette(T, shape, dilate=1)
    model = tr.model_depth(T, shape)
    cols = np.flatnonzero(sil.any(0))
    part = sil.copy()
    part[:, cols[len(cols) // 2] :] = False  # segmentation kept only one half of the object
    depth = np.where(np.isfinite(model), model, 1.0)
    alone = tr.iou(part, T)
    assert 0.4 < alone < 0.6
    assert tr.iou(part, T, depth=depth) > 0.95  # the other half is where the mesh says: matched
    behind = np.where(part, depth, depth + 0.1)  # the rest of the outline is background: no match
    assert tr.iou(part, T, depth=behind) == pytest.approx(alone)


def test_a_frame_whose_object_the_hand_mostly_hides_is_invalid_and_holds_the_last_pose():
    """A skin-coloured occluder in front of three quarters of the mug: what is left of it no
    longer says where it is (the tracker would follow the sliver), so the frame is flagged."""
    from tests.perception.conftest import to_camera

    c = render(4, hand=False)
    rgb, depth = c.rgb.copy(), c.depth.copy()
    tr = ObjectTracker(*c.mesh, c.K, ObjectParseConfig(), seed=0)
    sil = tr.silhouette(to_camera(c.T_world_camera[2], c.T_world_object[2]), depth[2].shape, dilate=2)
    v, u = np.nonzero(sil)
    cut = u.min() + 0.75 * (u.max() - u.min())
    cover = np.zeros_like(sil)
    cover[v.min() - 3 : v.max() + 4, u.min() - 3 : int(cut)] = True
    rgb[2][cover] = (225, 170, 140)  # skin
    depth[2][cover] = depth[2][cover] - 0.08  # in front of the mug
    track = tr.track(rgb, depth, fps=c.fps)
    assert track.trajectory.valid.tolist() == [True, True, False, True], track.method
    assert track.method[2].endswith("+occluded") and track.visible[2] < ObjectParseConfig().min_visible
    assert track.visible[[0, 1, 3]].min() > 0.7
    assert np.array_equal(track.trajectory.T_object[2], track.trajectory.T_object[1])
