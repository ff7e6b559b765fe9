"""Retargeting a human hand trajectory, to every robot hand: targets, limits and couplings,
smoothness, the copy variant, bad input, and the RobotTrajectory record."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import roma
import torch

from artifacts_schema import McapReader, RobotTrajectoryRecord, SchemaError
from gen2real.config import load_config
from gen2real.hand import HandModel
from gen2real.hand.limits import JointLimits
from gen2real.retarget.human import human_chain_length, human_targets, robot_chain_length
from gen2real.retarget.pipeline import retarget_hand
from gen2real.robot.config import RobotConfig, robot_names
from gen2real.trajectory import HandTrajectory

#: the robot / human wrist-to-middle-fingertip ratio ``scale: auto`` gives each hand
AUTO_SCALE = {"inspire_right": (1.05, 1.3), "tri_right": (0.95, 1.05)}  # the Inspire is the larger hand


@pytest.fixture(scope="module", params=robot_names())
def robot(request):
    return RobotConfig.load(request.param)


@pytest.fixture(scope="module")
def kin(robot):
    return robot.build()


def _human(T=40, noise=0.0, seed=0, fps=15.0) -> HandTrajectory:
    """A human hand closing from flat to 70 % flexion while it turns and moves, in the world."""
    g = np.random.default_rng(seed)
    limits = JointLimits(dtype=torch.float64)
    s = torch.linspace(0.0, 0.7, T, dtype=torch.float64)
    pose = limits.flexion_pose(s, batch=(T,))
    pose = pose + noise * torch.as_tensor(g.normal(size=pose.shape))
    base = roma.rotvec_to_rotmat(torch.tensor([math.pi, 0.0, 0.0], dtype=torch.float64))  # palm down
    turn = roma.rotvec_to_rotmat(torch.stack([torch.zeros(T), torch.zeros(T), torch.linspace(0, 0.6, T)], 1).double())
    orient = roma.rotmat_to_rotvec(turn @ base)
    transl = torch.stack([torch.linspace(0.0, 0.1, T), torch.zeros(T), torch.full((T,), 0.15)], 1).double()
    transl = transl + noise * 0.05 * torch.as_tensor(g.normal(size=transl.shape))
    kp = HandModel(dtype=torch.float64)(orient, pose, transl, with_points=False).keypoints
    return HandTrajectory(orient.numpy(), transl.numpy(), pose.numpy(), kp.numpy(), fps, "world")


def test_joint_map_follows_the_human_flexion(robot, kin):
    hand = _human()
    ht = human_targets(hand, robot, kin, 1.0)
    index = list(kin.actuated).index("index_proximal_joint")
    assert torch.all(ht.joints[1:, index] > ht.joints[:-1, index])  # the hand closes, so does the map
    assert torch.allclose(ht.tips, ht.tips_unscaled)  # scale 1 keeps the human's contact points
    wide = human_targets(hand, robot, kin, 1.5)
    d0 = (ht.tips - ht.wrist_t[:, None]).norm(dim=-1)
    assert torch.allclose((wide.tips - wide.wrist_t[:, None]).norm(dim=-1), 1.5 * d0)


def test_auto_scale_is_the_chain_length_ratio(robot, kin):
    hand = _human()
    human = human_chain_length(hand.keypoints)
    assert human == pytest.approx(0.092 + 0.0445 + 0.027 + 0.023, abs=2e-3)  # the model's middle finger
    ht = human_targets(hand, robot, kin, "auto")
    assert ht.scale == pytest.approx(robot_chain_length(kin, "middle_tip") / human)
    lo, hi = AUTO_SCALE[robot.name]
    assert lo < ht.scale < hi


def test_retargeting_respects_limits_and_couplings(robot, kin):
    cfg = load_config("default").retarget
    out = retarget_hand(_human(), robot, cfg, kin=kin)
    lo, hi = kin.joint_lower.numpy(), kin.joint_upper.numpy()
    order = [kin.names.index(j) for j in robot.joints]
    assert np.all(out.joints >= lo[order] - 1e-12) and np.all(out.joints <= hi[order] + 1e-12)
    by_name = dict(zip(robot.joints, out.joints.T, strict=True))
    for c in robot.couplings:
        assert np.allclose(by_name[c.follower], c.multiplier * by_name[c.source] + c.offset, atol=1e-12)
    assert np.allclose(out.actuators, np.stack([by_name[j] for j in robot.actuated], 1))
    assert out.metrics["joint_limit_violation_rad_max"] == 0.0
    assert out.metrics["tip_error_mm_mean"] < 20.0
    assert np.allclose(out.tip_error, np.linalg.norm(out.tips - out.tip_targets, axis=-1).mean(-1))
    R = out.T_world_wrist[:, :3, :3]
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-9)


def test_smoothness_term_calms_a_noisy_trajectory(robot, kin):
    noisy = _human(noise=0.08, seed=3)
    base = load_config("default").retarget
    rough = retarget_hand(noisy, robot, base.model_copy(update={"smooth_weight": 0.0}), kin=kin)
    smooth = retarget_hand(noisy, robot, base.model_copy(update={"smooth_weight": 0.05}), kin=kin)

    def accel(out):
        return float(np.abs(np.diff(out.actuators, 2, axis=0)).mean())

    assert accel(smooth) < 0.7 * accel(rough)
    assert smooth.metrics["tip_error_mm_mean"] < rough.metrics["tip_error_mm_mean"] + 3.0


def test_copy_variant_is_the_joint_map_and_the_wrist(robot, kin):
    hand = _human()
    cfg = load_config("default", ["retarget.method=copy"]).retarget
    out = retarget_hand(hand, robot, cfg, kin=kin)
    ht = human_targets(hand, robot, kin, 1.0)
    idx = [list(kin.actuated).index(j) for j in robot.actuated]
    assert np.allclose(out.actuators, ht.joints.clamp(kin.lower, kin.upper).numpy()[:, idx])
    assert np.allclose(out.T_world_wrist[:, :3, 3], hand.transl)
    assert np.allclose(out.T_world_wrist[:, :3, :3], ht.wrist_R.numpy())
    optimized = retarget_hand(hand, robot, load_config("default").retarget, kin=kin)
    assert optimized.metrics["tip_error_mm_mean"] < 0.5 * out.metrics["tip_error_mm_mean"]


def test_nan_in_the_human_trajectory_is_refused(robot, kin):
    """A NaN keypoint never reaches the solver: the hand trajectory refuses it, naming the field."""
    hand = _human()
    kp = hand.keypoints.copy()
    kp[5, 17, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite values in keypoints"):
        retarget_hand(replace(hand, keypoints=kp), robot, load_config("default").retarget, kin=kin)


def test_a_camera_frame_hand_is_refused(robot, kin):
    hand = _human(T=4).transformed(np.eye(4), "camera")
    with pytest.raises(ValueError, match="world-frame hand trajectory"):
        retarget_hand(hand, robot, load_config("quick").retarget, kin=kin)


def _record(robot, kin):
    hand = _human(T=12)
    out = retarget_hand(hand, robot, load_config("default").retarget, kin=kin)
    return RobotTrajectoryRecord(
        object_id="025_mug", robot=robot.name, demo_source="ground_truth", source_id="ab" * 32, method="optimize",
        fps=hand.fps, joint_names=tuple(robot.joints), actuator_names=tuple(robot.actuators),
        actuated_joints=tuple(robot.actuated), tip_names=out.tip_names,
        human_keypoints=tuple(robot.fingertips[t] for t in out.tip_names), scale=out.scale,
        times=hand.times, T_world_wrist=out.T_world_wrist, joints=out.joints, actuators=out.actuators,
        tips=out.tips, tip_targets=out.tip_targets, tip_error=out.tip_error, frames_tf=out.frames_tf,
        T_parent_link=out.T_parent_link,
    )  # fmt: skip


def test_robot_trajectory_mcap_round_trip(tmp_path, robot, kin):
    rec = _record(robot, kin)
    path = tmp_path / "robot_trajectory.mcap"
    rec.write_mcap(path, {"stage": "retarget"}, {"method": "optimize"})
    back = RobotTrajectoryRecord.read_mcap(path)
    for name in RobotTrajectoryRecord._ARRAYS:
        assert np.array_equal(getattr(back, name), getattr(rec, name)), name
    assert back.joint_names == rec.joint_names and back.frames_tf == rec.frames_tf
    with McapReader(path) as r:
        topics = r.topics()
        states = [m.value for m in r.messages(["/robot/joint_states"])]
        tfs = [m.value for m in r.messages(["/tf"])]
    assert topics["/robot/joint_states"] == "gen2real.JointState" and topics["/tf"] == "foxglove.FrameTransforms"
    assert len(states) == len(tfs) == 12 and states[3]["position"] == pytest.approx(list(rec.joints[3]))
    # /tf: world -> wrist, then every link from its parent; composing them gives the fingertips
    from artifacts_schema.foxglove import decode_frame_transforms

    tf = decode_frame_transforms(tfs[7])
    parent = {c: p for p, c in tf}
    T = np.eye(4)
    f = "robot/index_tip"
    while f != "world":
        T = tf[(parent[f], f)] @ T
        f = parent[f]
    assert np.allclose(T[:3, 3], rec.tips[7, rec.tip_names.index("index_tip")], atol=1e-6)


def test_robot_trajectory_refuses_bad_arrays(robot, kin):
    rec = _record(robot, kin)
    joints = rec.joints.copy()
    joints[2, 3] = np.nan
    with pytest.raises(SchemaError, match="joints holds NaN"):
        RobotTrajectoryRecord(**{**rec.__dict__, "joints": joints})
    with pytest.raises(SchemaError, match="tips has shape"):
        RobotTrajectoryRecord(**{**rec.__dict__, "tips": rec.tips[:, :-1]})


def test_finger_shape_keypoints_pull_the_links_onto_the_human_joints(robot, kin):
    cfg = load_config("default").retarget
    human = _human(noise=0.02)
    with_shape = retarget_hand(human, robot, cfg, kin=kin).metrics
    tips_only = retarget_hand(human, robot, cfg.model_copy(update={"shape_weight": 0.0}), kin=kin).metrics
    assert robot.keypoints and with_shape["keypoint_error_mm_mean"] < 0.7 * tips_only["keypoint_error_mm_mean"]
    assert with_shape["tip_error_mm_mean"] < tips_only["tip_error_mm_mean"] + 10.0  # the tips stay close
    assert set(with_shape["keypoint_error_mm_per_keypoint"]) == set(robot.keypoints)


def test_keypoint_solver_needs_keypoint_targets(robot, kin):
    from gen2real.retarget.optimizer import Retargeter, RetargetWeights

    ht = human_targets(_human(T=4), robot, kin, 1.0)
    solver = Retargeter(kin, RetargetWeights(shape=0.5), keypoint_frames=tuple(robot.keypoints))
    with pytest.raises(ValueError, match="keypoints"):
        solver(ht.tips, ht.wrist_R)


def test_wrist_position_term_holds_the_wrist_near_the_human_wrist(robot, kin):
    cfg = load_config("default").retarget
    human = _human(noise=0.02)
    free = retarget_hand(human, robot, cfg.model_copy(update={"wrist_position_weight": 0.0}), kin=kin)
    held = retarget_hand(human, robot, cfg.model_copy(update={"wrist_position_weight": 10.0}), kin=kin)
    off_free = free.metrics["wrist_position_mm_mean"]
    off_held = held.metrics["wrist_position_mm_mean"]
    gap = np.linalg.norm(held.T_world_wrist[:, :3, 3] - human.transl, axis=1).mean() * 1e3
    assert off_held == pytest.approx(gap, abs=0.01)
    assert off_held < 0.3 * off_free and off_held < 5.0
    assert held.metrics["tip_error_mm_mean"] >= free.metrics["tip_error_mm_mean"] - 1e-6  # the tips pay for it


def test_wrist_position_weight_needs_the_human_wrist(robot, kin):
    from gen2real.retarget.optimizer import Retargeter, RetargetWeights

    ht = human_targets(_human(T=4), robot, kin, 1.0)
    with pytest.raises(ValueError, match="wrist position"):
        Retargeter(kin, RetargetWeights(position=1.0))(ht.tips, ht.wrist_R)
