"""The object's unseen frames: held while nothing lifts it, carried once the gripping hand does."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from gen2real.perception.gaps import CARRIED, HELD, SEEN, fill_object_gaps
from gen2real.perception.object_track import sample_model
from gen2real.trajectory import HandTrajectory, ObjectTrajectory

pytestmark = pytest.mark.smoke

N, SIDE = 30, 0.05  # frames; a 5 cm cube standing on the table, its frame at the bottom centre
CUBE = trimesh.creation.box((SIDE, SIDE, SIDE), transform=trimesh.transformations.translation_matrix((0, 0, SIDE / 2)))
POINTS, NORMALS = sample_model(CUBE.vertices, CUBE.faces, 1500, 0)


def _hand(wrist_z: np.ndarray, tips: str, closed_from: int, yaw_deg: float = 0.0, low_at: int = 16) -> HandTrajectory:
    """A hand above the cube: its wrist at ``wrist_z``, lowest at ``low_at``; from ``closed_from``
    on, its thumb and index tips move with the wrist, and where it is lowest they are 1 cm off
    the cube at half its height on opposite sides (``tips="pinch"``) or both over its top
    (``"hover"``); before, 6 cm off its sides. The wrist turns by ``yaw_deg`` over the clip."""
    kp = np.zeros((N, 21, 3))
    R = Rotation.from_euler("z", yaw_deg * np.arange(N)[:, None] / (N - 1), degrees=True)
    w = np.stack([np.zeros(N), np.zeros(N), wrist_z], 1)
    c = low_at
    at_close = {"pinch": {16: (-0.035, 0, 0.025), 17: (0.035, 0, 0.025)},  # 1 cm off opposite faces
                "hover": {16: (-0.01, 0, 0.06), 17: (0.01, 0, 0.06)}}[tips]  # fmt: skip  # 1 cm over the top
    for i in range(N):
        kp[i, 0] = w[i]
        kp[i, 1:] = w[i] + (0.0, 0.0, 0.05)  # the other joints and tips: far above the cube
        for j, p in at_close.items():
            if i < closed_from:  # open: 6 cm off the cube's sides
                kp[i, j] = (np.sign(p[0]) * 0.085, 0.0, 0.025)
            else:  # closed: moving rigidly with the wrist from the closing frame
                kp[i, j] = w[i] + (R[i] * R[c].inv()).apply(np.asarray(p) - w[c])
    return HandTrajectory(R.as_rotvec(), kp[:, 0], np.zeros((N, 45)), kp, fps=10.0)


def _cube(seen_until: int, seen_again: int | None = None) -> ObjectTrajectory:
    valid = np.zeros(N, bool)
    valid[:seen_until] = True
    T = np.repeat(np.eye(4)[None], N, 0)
    if seen_again is not None:
        valid[seen_again:] = True
        T[seen_again:, :3, 3] = (0.0, 0.0, 0.08)  # seen again, 8 cm up
    return ObjectTrajectory(T, 10.0, "world", valid)


def _wrist(lift_m: float = 0.1) -> np.ndarray:
    """Down from 25 cm to 10 cm by frame 16, still while the fingers close, up ``lift_m`` from
    frame 20 to the last."""
    return np.interp(np.arange(N), [0, 16, 20, N - 1], [0.25, 0.10, 0.10, 0.10 + lift_m])


def test_an_unseen_object_stays_until_the_gripping_hand_lifts_it_then_goes_with_it():
    hand = _hand(_wrist(), "pinch", closed_from=14)
    obj, labels = fill_object_gaps(hand, _cube(seen_until=10), POINTS, NORMALS, grip_m=0.03)
    assert labels[:10] == [SEEN] * 10
    assert labels[10:16] == [HELD] * 6  # gripping from frame 14, but the wrist still comes down: it rests
    assert labels[16:] == [CARRIED] * 14  # from the wrist's lowest, before it rises
    assert np.allclose(obj.T_object[:21], np.eye(4))
    # carried: up with the wrist, 10 cm by the end, upright
    assert obj.T_object[-1, 2, 3] == pytest.approx(0.10, abs=1e-9)
    assert np.allclose(obj.T_object[-1, :3, :3], np.eye(3))


def test_a_turning_wrist_turns_the_carried_object_about_the_wrist():
    hand = _hand(_wrist(), "pinch", closed_from=14, yaw_deg=40.0)
    obj, _ = fill_object_gaps(hand, _cube(seen_until=10), POINTS, NORMALS, grip_m=0.03)
    turned = Rotation.from_matrix(obj.T_object[-1, :3, :3]).as_euler("xyz", degrees=True)
    assert turned[2] == pytest.approx(40.0 * (1 - 16 / (N - 1)), abs=1e-6)  # the wrist's turn since the grasp
    assert np.allclose(turned[:2], 0.0, atol=1e-6)


def test_fingertips_over_one_face_do_not_carry_it():
    hand = _hand(_wrist(), "hover", closed_from=14)
    obj, labels = fill_object_gaps(hand, _cube(seen_until=10), POINTS, NORMALS, grip_m=0.03)
    assert labels[10:] == [HELD] * 20
    assert np.allclose(obj.T_object, np.eye(4))


def test_an_open_hand_that_rises_does_not_carry_it():
    hand = _hand(_wrist(), "pinch", closed_from=N, low_at=N - 1)  # never closes
    _, labels = fill_object_gaps(hand, _cube(seen_until=10), POINTS, NORMALS, grip_m=0.03)
    assert HELD in labels and CARRIED not in labels


def test_a_gap_closed_by_a_seen_frame_meets_it_without_a_jump():
    hand = _hand(_wrist(lift_m=0.05), "pinch", closed_from=14)
    obj, labels = fill_object_gaps(hand, _cube(seen_until=10, seen_again=25), POINTS, NORMALS, grip_m=0.03)
    assert labels[25:] == [SEEN] * 5
    z = obj.T_object[:, 2, 3]
    assert np.all(np.diff(z[9:26]) >= -1e-12)  # rises to the seen 8 cm without going back
    assert np.max(np.diff(z[9:26])) < 0.02  # and no jump onto the seen frame
    assert z[25] == pytest.approx(0.08)


def test_without_a_seen_frame_nothing_is_filled():
    hand = _hand(_wrist(), "pinch", closed_from=14)
    obj = ObjectTrajectory(np.repeat(np.eye(4)[None], N, 0), 10.0, "world", np.zeros(N, bool))
    filled, labels = fill_object_gaps(hand, obj, POINTS, NORMALS, grip_m=0.03)
    assert labels == [HELD] * N and filled is obj
