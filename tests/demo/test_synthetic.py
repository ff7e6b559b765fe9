"""The synthetic demonstrator: instructions change the GroundTruth grasp, defects are knobs,
the object follows the hand, and Video / GroundTruth round-trip through MCAP."""

import numpy as np
import pytest
import torch

from artifacts_schema import GroundTruthRecord, VideoRecord
from gen2real.config import load_config
from gen2real.demo.language import StrategyBook
from gen2real.demo.synthetic import make_demonstration
from gen2real.hand import HandModel
from gen2real.objects.sdf import convex_parts_sdf
from gen2real.scene import make_scene
from gen2real.sim import ObjectBody

_KNOBS = ("hand_jitter_m", "hand_jitter_rad", "penetration_m", "object_position_drift_m", "object_scale_drift",
          "camera_drift_m", "camera_drift_deg", "flicker")  # fmt: skip
NO_DEFECTS = [f"video.defects.{k}=0" for k in _KNOBS]


@pytest.fixture(scope="module")
def mug(catalog, mug_collision, quick_config):
    info = catalog.get("025_mug")
    mesh = info.load_mesh()
    record = mug_collision[0]
    scene = make_scene(ObjectBody((mesh.vertices, mesh.faces), record.parts, record.mass), quick_config.scene, 0,
                       object_id="025_mug", object_name=info.name, collision_asset_id="0" * 64,
                       source_mesh_sha256=info.mesh_sha256).record  # fmt: skip
    return mesh, record, scene


def _demo(mug, instruction, overrides=(), seed=0):
    mesh, record, scene = mug
    cfg = load_config("quick", list(overrides))
    strategy = StrategyBook().choose("025_mug", instruction)
    return strategy, make_demonstration(strategy, (mesh.vertices, mesh.faces), record.parts, scene.T_world_object,
                                        scene.T_world_camera, cfg.scene, cfg.video, seed)  # fmt: skip


def _tips_in_object_frame(demo, frame):
    hand = HandModel(dtype=torch.float64)
    m = demo.clean.hand
    with torch.no_grad():
        kp = hand(torch.tensor(m.global_orient[frame]), torch.tensor(m.pose[frame]), torch.tensor(m.transl[frame]),
                  with_points=False).keypoints.numpy()  # fmt: skip
    assert np.array_equal(kp, m.keypoints[frame])  # the trajectory's keypoints are its motion's own
    T = np.linalg.inv(demo.clean.object.T_object[frame])
    return kp[16:] @ T[:3, :3].T + T[:3, 3]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("instruction", "part"), [("pick up the mug by its handle", "handle"), ("grasp the mug around its body", "body")]
)
def test_ground_truth_contacts_follow_the_instruction(mug, instruction, part):
    strategy, demo = _demo(mug, instruction)
    assert strategy.part.name == part
    closed = int(np.flatnonzero(demo.clean.phase == 2)[-1])
    tips = _tips_in_object_frame(demo, closed)
    near = np.abs(convex_parts_sdf(mug[1].parts, tips)) < 0.012  # fingertips touching the object
    lo, hi = np.asarray(strategy.part.box_min), np.asarray(strategy.part.box_max)
    gap = np.linalg.norm(np.maximum(lo - tips, 0) + np.maximum(tips - hi, 0), axis=1)
    on_part = near & (gap < 0.01)
    assert near.sum() >= 3 and on_part.sum() > near.sum() / 2


@pytest.mark.slow
def test_defects_are_knobs_and_the_object_follows_the_hand(mug):
    _, clean = _demo(mug, "pick up the mug by its handle", NO_DEFECTS)
    assert np.allclose(clean.rendered.hand.transl, clean.clean.hand.transl)
    assert np.allclose(clean.rendered.hand.keypoints, clean.clean.hand.keypoints)
    assert np.allclose(clean.rendered.object.T_object, clean.clean.object.T_object)
    assert np.allclose(clean.object_scale, 1.0) and np.allclose(clean.camera_poses, clean.camera_poses[0])
    _, flawed = _demo(mug, "pick up the mug by its handle")
    jitter = np.linalg.norm(flawed.rendered.hand.transl - flawed.clean.hand.transl, axis=1)
    assert 0.002 < np.median(jitter) < 0.02
    # the rendered hand's keypoints follow its own (jittered) motion, not the clean one's
    assert np.abs(flawed.rendered.hand.keypoints - flawed.clean.hand.keypoints).max() > 0.002
    assert np.allclose(flawed.rendered.hand.with_keypoints().keypoints, flawed.rendered.hand.keypoints)
    assert flawed.object_scale[-1] == pytest.approx(1.04)
    assert not np.allclose(flawed.camera_poses[-1], flawed.camera_poses[0])
    assert not np.array_equal(flawed.rgb, clean.rgb)
    # lift: the object rises with the hand and keeps its pose relative to the wrist
    m = clean.clean
    T_obj = m.object.T_object
    assert m.hand.frame == m.object.frame == "world" and np.array_equal(m.times, np.arange(len(T_obj)) / clean.fps)
    assert T_obj[-1, 2, 3] - T_obj[0, 2, 3] == pytest.approx(0.10, abs=1e-6)
    lift = np.flatnonzero(m.grasped)
    rel = [np.linalg.norm(T_obj[i][:3, 3] - m.hand.transl[i]) for i in lift]
    assert np.ptp(rel) < 1e-9
    # the hand is in the picture: skin-coloured pixels where the table is grey
    skin = (clean.rgb[..., 0].astype(int) - clean.rgb[..., 2].astype(int)) > 40
    assert skin[len(skin) // 2].sum() > 50


@pytest.mark.slow
def test_video_and_ground_truth_round_trip(mug, tmp_path):
    _mesh, _record, scene = mug
    _, demo = _demo(mug, "pick up the mug by its handle")
    video = VideoRecord("025_mug", "a" * 64, "synthetic", "pick up the mug by its handle", demo.fps, demo.rgb,
                        scene.camera, scene.T_world_camera)  # fmt: skip
    video.write_mcap(tmp_path / "v.mcap", {}, {})
    back = VideoRecord.read_mcap(tmp_path / "v.mcap")
    assert np.array_equal(back.rgb, demo.rgb) and back.fps == demo.fps
    gt = GroundTruthRecord.from_trajectories(
        object_id="025_mug", video_id="b" * 64, hand_clean=demo.clean.hand, hand_rendered=demo.rendered.hand,
        object_clean=demo.clean.object, object_rendered=demo.rendered.object, T_world_camera=demo.camera_poses,
        object_scale=demo.object_scale, grasped=demo.clean.grasped, phase=demo.clean.phase, depth=demo.depth,
        strategy={"name": "x"}, grasp={}, shape={}, defects={},
    )  # fmt: skip
    gt.write_mcap(tmp_path / "g.mcap", {}, {})
    g2 = GroundTruthRecord.read_mcap(tmp_path / "g.mcap")
    for name in ("hand_clean", "hand_rendered"):
        for field in ("global_orient", "transl", "pose", "keypoints"):
            assert getattr(getattr(g2, name), field).tobytes() == getattr(getattr(gt, name), field).tobytes()
    assert g2.hand_rendered.fps == demo.fps and g2.hand_rendered.frame == "world" and g2.hand_rendered.valid.all()
    assert g2.object_clean.T_object.tobytes() == demo.clean.object.T_object.tobytes()
    assert g2.object_rendered.T_object.tobytes() == demo.rendered.object.T_object.tobytes()
    assert g2.depth.tobytes() == demo.depth.tobytes() and np.array_equal(g2.grasped, demo.clean.grasped)
