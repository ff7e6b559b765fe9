"""Grasp closure of the anchor (gen2real.control.anchor) on a synthetic can."""

import numpy as np
import pytest

from gen2real.control import with_closure
from gen2real.control.env import GraspEnv
from gen2real.control.synthetic import box_task, can_task


def _replay(task, cfg):
    env = GraspEnv(task, cfg.model_copy(update={"terminate_on_failure": False}), mode="replay")
    env.reset(options={"motion": (0.0, 0.0, 0.0)})
    while True:
        _, _, term, trunc, info = env.step(np.zeros(env.action_space.shape))
        if term or trunc:
            return info["trial"], env.state()["T_object"]


@pytest.fixture(scope="module")
def can(control_cfg):
    return can_task(control_cfg)


def test_closure_turns_a_non_grasping_anchor_into_a_lift(can, control_cfg):
    raw, T_raw = _replay(can, control_cfg)
    assert not raw["success"] and T_raw[2, 3] < 0.06  # the open hand leaves the can on the table
    closed = with_closure(can, control_cfg)
    rep = closed.closure
    assert rep is not None and sum(rep["contact"][a] for a in ("index", "middle", "ring", "pinky")) >= 3
    trial, T = _replay(closed, control_cfg)
    assert trial["success"], trial
    assert T[2, 3] > 0.05 + 0.07  # lifted most of the reference's 10 cm


def test_closure_shape_of_the_anchor(can, control_cfg):
    closed = with_closure(can, control_cfg)
    ref, new, k_g = can.reference, closed.reference, closed.closure["grasp_step"]
    cfg = control_cfg.anchor
    n_win = round(cfg.close_seconds / ref.dt)
    # before the closing window: the retargeted anchor itself
    assert np.allclose(new.actuated[: k_g - n_win], ref.actuated[: k_g - n_win])
    assert np.allclose(new.T_world_wrist[: k_g - n_win], ref.T_world_wrist[: k_g - n_win])
    # fingers closed past the open anchor and within the actuated range; held from the grasp on
    fingers = slice(2, 6)
    assert np.all(new.actuated[k_g, fingers] > ref.actuated[k_g, fingers] + 0.3)
    assert np.all(new.actuated[k_g:] == new.actuated[k_g]) and np.all(new.actuated <= 1.47 + 1e-9)
    # the wrist rides rigidly with the object reference after the grasp
    rel = np.linalg.inv(new.T_world_object[k_g:]) @ new.T_world_wrist[k_g:]
    assert np.allclose(rel, rel[0], atol=1e-9)
    # couplings hold in the closed anchor's joints
    robot = can.robot
    for c in robot.couplings:
        f, s = robot.joints.index(c.follower), robot.joints.index(c.source)
        assert np.allclose(new.joints[:, f], c.multiplier * new.joints[:, s] + c.offset)


def test_closure_off_or_no_lift_leaves_the_anchor(can, control_cfg):
    off = with_closure(
        can, control_cfg.model_copy(update={"anchor": control_cfg.anchor.model_copy(update={"closure": False})})
    )
    assert off is can
    push = box_task(control_cfg, kind="push")  # the reference slides, never lifts
    same = with_closure(push, control_cfg)
    assert same.closure is None and np.array_equal(same.reference.actuated, push.reference.actuated)
