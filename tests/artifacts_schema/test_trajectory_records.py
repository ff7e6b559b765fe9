"""The library's hand and object trajectory types (gen2real.trajectory) and the records that
carry them: validation, the one motion-to-keypoints implementation, frame changes, and exact
MCAP round trips of HandTrajectory, ObjectTrajectory, InteractionTrajectory and GroundTruth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from artifacts_schema import (
    GroundTruthRecord,
    HandTrajectoryRecord,
    InteractionTrajectoryRecord,
    McapReader,
    McapWriter,
    ObjectTrajectoryRecord,
    SchemaError,
    UnknownSchemaVersionError,
)
from gen2real.hand import HandModel, HandShape, JointLimits
from gen2real.trajectory import HandTrajectory, ObjectTrajectory, TrajectoryError, keypoints_from

pytestmark = pytest.mark.smoke

FPS = 8.0


def _rigid(rng, n: int) -> np.ndarray:
    T = np.repeat(np.eye(4)[None], n, axis=0)
    T[:, :3, :3] = Rotation.random(n, random_state=rng.integers(1 << 31)).as_matrix()
    T[:, :3, 3] = rng.normal(0.0, 0.3, (n, 3))
    return T


def _motion(rng, n: int = 5):
    """A hand closing from 10 % to 60 % flexion while it turns and moves (any frame)."""
    limits = JointLimits(dtype=torch.float64)
    pose = limits.flexion_pose(torch.linspace(0.1, 0.6, n, dtype=torch.float64), batch=(n,)).numpy()
    orient = Rotation.random(n, random_state=rng.integers(1 << 31)).as_rotvec()
    transl = rng.normal(0.0, 0.2, (n, 3))
    return orient, transl, pose


def _hand(rng, n: int = 5, frame: str = "camera") -> HandTrajectory:
    orient, transl, pose = _motion(rng, n)
    valid = np.ones(n, bool)
    valid[1] = False
    conf = np.where(valid, rng.uniform(0.2, 1.0, n), 0.0)
    return HandTrajectory.from_motion(orient, transl, pose, fps=FPS, frame=frame, valid=valid, confidence=conf,
                                      scale=1.07)  # fmt: skip


def _object(rng, n: int = 5, frame: str = "camera") -> ObjectTrajectory:
    return ObjectTrajectory(_rigid(rng, n), FPS, frame, valid=np.arange(n) != 2, fitness=rng.uniform(0, 1, n))


def test_keypoints_are_the_hand_models_forward_kinematics():
    rng = np.random.default_rng(0)
    orient, transl, pose = _motion(rng)
    model = HandModel(n_points=200, dtype=torch.float64)
    to = torch.as_tensor
    with torch.no_grad():
        plain = model(to(orient), to(pose), to(transl), with_points=False).keypoints.numpy()
        shape = HandShape(torch.full((5,), 0.9, dtype=torch.float64), torch.ones((5, 5), dtype=torch.float64))
        scaled = model(to(orient), to(pose), to(transl), shape=shape, with_points=False).keypoints.numpy()
    assert np.array_equal(keypoints_from(orient, transl, pose), plain)
    assert np.allclose(keypoints_from(orient, transl, pose, scale=0.9), scaled, atol=1e-15)
    assert np.allclose(keypoints_from(orient, transl, pose, model=HandModel(n_points=50)), plain, atol=1e-6)
    hand = HandTrajectory.from_motion(orient, transl, pose, fps=FPS, scale=0.9)
    assert np.array_equal(hand.keypoints, keypoints_from(orient, transl, pose, scale=0.9))
    moved = HandTrajectory(orient, transl, pose, np.zeros((5, 21, 3)), FPS)  # e.g. keypoints a parser observed
    assert np.array_equal(moved.with_keypoints().keypoints, plain)


def test_hand_trajectory_checks_its_arrays():
    rng = np.random.default_rng(1)
    h = _hand(rng)
    assert h.frames == 5 and np.array_equal(h.times, np.arange(5) / FPS)
    bare = HandTrajectory(h.global_orient, h.transl, h.pose, h.keypoints, FPS)
    assert bare.frame == "world" and bare.valid.all() and np.array_equal(bare.confidence, np.ones(5))
    with pytest.raises(TrajectoryError, match=r"pose must have shape \(5, 45\)"):
        HandTrajectory(h.global_orient, h.transl, h.pose[:, :44], h.keypoints, FPS)
    kp = h.keypoints.copy()
    kp[3, 17, 0] = np.nan
    with pytest.raises(TrajectoryError, match=r"non-finite values in keypoints \(first at index \[3, 17, 0\]\)"):
        HandTrajectory(h.global_orient, h.transl, h.pose, kp, FPS)
    with pytest.raises(TrajectoryError, match="frame must be one of"):
        HandTrajectory(h.global_orient, h.transl, h.pose, h.keypoints, FPS, frame="wrist")
    with pytest.raises(TrajectoryError, match="fps must be a positive"):
        HandTrajectory(h.global_orient, h.transl, h.pose, h.keypoints, 0.0)
    with pytest.raises(TrajectoryError, match=r"confidence must lie in \[0, 1\]"):
        HandTrajectory(h.global_orient, h.transl, h.pose, h.keypoints, FPS, confidence=np.full(5, 1.5))
    with pytest.raises(TrajectoryError, match="valid must be"):
        HandTrajectory(h.global_orient, h.transl, h.pose, h.keypoints, FPS, valid=np.full(5, 0.5))
    with pytest.raises(TrajectoryError, match="at least one frame"):
        HandTrajectory(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 45)), np.zeros((0, 21, 3)), FPS)


def test_a_frame_change_moves_the_wrist_and_keypoints_as_one_rigid_body():
    """Camera -> world per frame and back is the identity, and the moved keypoints are the moved
    motion's own: the wrist rotation is composed on the correct side."""
    rng = np.random.default_rng(2)
    h = _hand(rng)
    T_wc = _rigid(rng, h.frames)
    w = h.transformed(T_wc, "world")
    assert w.frame == "world" and np.array_equal(w.pose, h.pose) and np.array_equal(w.valid, h.valid)
    assert np.allclose(w.keypoints, w.with_keypoints().keypoints, atol=1e-12)
    assert np.allclose(w.wrist_poses(), T_wc @ h.wrist_poses(), atol=1e-12)
    back = w.transformed(np.linalg.inv(T_wc), "camera")
    assert np.allclose(back.keypoints, h.keypoints, atol=1e-12) and np.allclose(back.transl, h.transl, atol=1e-12)
    assert np.allclose(back.wrist_poses(), h.wrist_poses(), atol=1e-12)
    one = h.transformed(T_wc[0], "world")  # one transform for every frame
    assert np.allclose(one.keypoints[3], (T_wc[0, :3, :3] @ h.keypoints[3].T).T + T_wc[0, :3, 3], atol=1e-12)
    with pytest.raises(TrajectoryError, match="T_new_old must be"):
        h.transformed(T_wc[:2], "world")


def test_object_trajectory_checks_rigidity_and_changes_frame():
    rng = np.random.default_rng(3)
    o = _object(rng)
    T_wc = _rigid(rng, o.frames)
    w = o.transformed(T_wc, "world")
    assert np.allclose(w.T_object, T_wc @ o.T_object) and w.frame == "world" and np.array_equal(w.valid, o.valid)
    assert np.allclose(w.positions, w.T_object[:, :3, 3])
    bent = o.T_object.copy()
    bent[2, :3, :3] *= 1.01
    with pytest.raises(TrajectoryError, match=r"not a rigid transform in frame\(s\) \[2\]"):
        ObjectTrajectory(bent, FPS)
    with pytest.raises(TrajectoryError, match="fitness must lie"):
        ObjectTrajectory(o.T_object, FPS, fitness=np.full(5, -0.1))
    assert np.array_equal(ObjectTrajectory(o.T_object, FPS, valid=o.valid).fitness, o.valid.astype(float))


def test_hand_and_object_records_round_trip_exactly(tmp_path: Path):
    rng = np.random.default_rng(4)
    h = _hand(rng)
    rec = HandTrajectoryRecord.from_trajectory(h, object_id="025_mug", video_id="a" * 64, backend="fit",
                                               extra={"method": ["init"] + ["track"] * 4})  # fmt: skip
    assert isinstance(rec, HandTrajectory) and type(rec.trajectory()) is HandTrajectory
    rec.write_mcap(tmp_path / "h.mcap", {"stage": "parse"}, {})
    back = HandTrajectoryRecord.read_mcap(tmp_path / "h.mcap")
    for name in ("global_orient", "transl", "pose", "keypoints", "confidence"):
        assert getattr(back, name).tobytes() == getattr(h, name).tobytes(), name
    assert np.array_equal(back.valid, h.valid) and back.scale == h.scale and back.fps == FPS
    assert back.frame == "camera" and back.extra == rec.extra and back.backend == "fit"
    with McapReader(tmp_path / "h.mcap") as r:
        states = [m.value for m in r.messages(["/hand/state"])]
        skeletons = list(r.messages(["/hand/skeleton"]))
    assert [s["valid"] for s in states] == h.valid.tolist() and states[2]["confidence"] == h.confidence[2]
    assert len(skeletons) == int(h.valid.sum())  # an invalid frame draws no skeleton
    # the old keyword constructor still builds the same record
    same = HandTrajectoryRecord(object_id="025_mug", video_id="a" * 64, backend="fit", fps=FPS, frame="camera",
                                global_orient=h.global_orient, transl=h.transl, pose=h.pose, keypoints=h.keypoints,
                                scale=h.scale, valid=h.valid, confidence=h.confidence)  # fmt: skip
    assert np.array_equal(same.keypoints, rec.keypoints)
    kp = h.keypoints.copy()
    kp[0, 0, 0] = np.inf
    with pytest.raises(SchemaError, match="non-finite values in keypoints"):
        HandTrajectoryRecord(object_id="o", video_id="v", backend="fit", global_orient=h.global_orient,
                             transl=h.transl, pose=h.pose, keypoints=kp, fps=FPS)  # fmt: skip

    o = _object(rng)
    orec = ObjectTrajectoryRecord.from_trajectory(o, object_id="025_mug", video_id="a" * 64, backend="register")
    orec.write_mcap(tmp_path / "o.mcap", {}, {})
    oback = ObjectTrajectoryRecord.read_mcap(tmp_path / "o.mcap")
    assert oback.T_object.tobytes() == o.T_object.tobytes() and oback.fitness.tobytes() == o.fitness.tobytes()
    assert np.array_equal(oback.valid, o.valid) and type(oback.trajectory()) is ObjectTrajectory
    with pytest.raises(SchemaError, match="not a rigid transform"):
        ObjectTrajectoryRecord(object_id="o", video_id="v", backend="b", T_object=np.full((5, 4, 4), 2.0), fps=FPS)


def test_interaction_record_from_world_trajectories_round_trips(tmp_path: Path):
    rng = np.random.default_rng(5)
    n = 5
    T_wc = _rigid(rng, n)
    hand, obj = _hand(rng).transformed(T_wc, "world"), _object(rng).transformed(T_wc, "world")
    clouds = tuple(rng.normal(size=(7 + i, 3)).astype(np.float32) for i in range(n))
    it = InteractionTrajectoryRecord.from_trajectories(
        hand, obj, object_id="025_mug", video_id="a" * 64, backend="parsed", hand_backend="fit",
        object_backend="register", T_world_camera=T_wc, hand_points=clouds, object_points=clouds,
        alignment={"camera_mode": "kiss-icp"}, hand_extra={"method": ["track"] * n},
    )  # fmt: skip
    assert np.array_equal(it.times, hand.times) and it.fps == FPS
    it.write_mcap(tmp_path / "i.mcap", {}, {})
    back = InteractionTrajectoryRecord.read_mcap(tmp_path / "i.mcap")
    assert back.hand.keypoints.tobytes() == hand.keypoints.tobytes() and back.hand.scale == hand.scale
    assert back.object.T_object.tobytes() == obj.T_object.tobytes() and back.hand.extra == {"method": ["track"] * n}
    assert back.hand.backend == "fit" and back.object.backend == "register" and back.alignment == it.alignment
    assert all(np.array_equal(a, b) for a, b in zip(back.hand_points, clouds, strict=True))
    with pytest.raises(SchemaError, match="world-frame"):
        InteractionTrajectoryRecord.from_trajectories(
            _hand(rng), obj, object_id="o", video_id="v", backend="parsed", hand_backend="fit",
            object_backend="register", T_world_camera=T_wc, hand_points=clouds, object_points=clouds)  # fmt: skip
    slow = ObjectTrajectory(obj.T_object, FPS / 2, "world")
    with pytest.raises(SchemaError, match="disagree"):
        InteractionTrajectoryRecord.from_trajectories(
            hand, slow, object_id="o", video_id="v", backend="parsed", hand_backend="fit",
            object_backend="register", T_world_camera=T_wc, hand_points=clouds, object_points=clouds)  # fmt: skip


def _ground_truth(rng, n: int = 4) -> GroundTruthRecord:
    clean = HandTrajectory.from_motion(*_motion(rng, n), fps=FPS, frame="world")
    rendered = clean.transformed(_rigid(rng, 1)[0], "world")
    obj = ObjectTrajectory(_rigid(rng, n), FPS, "world")
    return GroundTruthRecord.from_trajectories(
        object_id="025_mug", video_id="b" * 64, hand_clean=clean, hand_rendered=rendered, object_clean=obj,
        object_rendered=obj.transformed(_rigid(rng, 1)[0], "world"),
        T_world_camera=_rigid(rng, n), object_scale=np.linspace(1.0, 1.04, n), grasped=np.arange(n) >= 2,
        phase=np.arange(n) % 4, depth=rng.uniform(0.3, 1.0, (n, 6, 8)).astype(np.float32), strategy={"name": "x"},
        grasp={}, shape={"scale": clean.scale}, defects={"flicker": 0.0},
    )  # fmt: skip


def test_ground_truth_holds_world_trajectories_and_round_trips(tmp_path: Path):
    rng = np.random.default_rng(6)
    gt = _ground_truth(rng)
    gt.write_mcap(tmp_path / "g.mcap", {}, {})
    back = GroundTruthRecord.read_mcap(tmp_path / "g.mcap")
    for name in ("hand_clean", "hand_rendered"):
        h, b = getattr(gt, name), getattr(back, name)
        assert b.keypoints.tobytes() == h.keypoints.tobytes() and b.global_orient.tobytes() == h.global_orient.tobytes()
        assert b.frame == "world" and b.fps == FPS and b.valid.all()  # GroundTruth has no invalid frame
    assert back.object_rendered.T_object.tobytes() == gt.T_world_object_rendered.tobytes()
    assert back.object_clean.valid.all() and np.array_equal(back.times, np.arange(4) / FPS)
    h = gt.hand_clean
    with pytest.raises(SchemaError, match="world-frame HandTrajectory of 4 frames"):  # four loose arrays are no hand
        GroundTruthRecord(**{**gt.__dict__, "hand_clean": (h.global_orient, h.transl, h.pose, h.keypoints)})
    with pytest.raises(SchemaError, match="world-frame HandTrajectory of 4 frames"):
        GroundTruthRecord(**{**gt.__dict__, "hand_clean": gt.hand_clean.transformed(np.eye(4), "camera")})
    with pytest.raises(SchemaError, match=r"T_world_camera must have shape \(4, 4, 4\)"):
        GroundTruthRecord(**{**gt.__dict__, "T_world_camera": gt.T_world_camera[:3]})


def test_a_trajectory_file_of_an_unknown_version_is_refused(tmp_path: Path):
    path = tmp_path / "future.mcap"
    with McapWriter(path) as w:
        w.add_metadata("provenance", {"artifact_type": "HandTrajectory", "schema_version": 99})
    with pytest.raises(UnknownSchemaVersionError, match="HandTrajectory schema version 99 is not known"):
        HandTrajectoryRecord.read_mcap(path)
