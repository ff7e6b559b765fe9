"""The object reference starts where the object rests and holds it until the lift
(gen2real.control.reference.rest_based, control.rest_reference)."""

from types import SimpleNamespace

import numpy as np
from scipy.spatial.transform import Rotation

from gen2real.control import grasp_task
from gen2real.control.reference import rest_based
from gen2real.control.synthetic import can_task


def _parsed(T_rest, t, t_lift=1.3):
    """A parse of an object lifted 10 cm from ``t_lift``: 1.5 cm above the rest pose and turned 4°
    at the first frame, wandering 4 cm in x (and back) while untouched, and a 1 cm dip below the
    table just before the lift (a parse's noise)."""
    T = np.repeat(T_rest[None], len(t), axis=0)
    T[:, :3, :3] = Rotation.from_euler("x", 4.0, degrees=True).as_matrix() @ T_rest[:3, :3]
    T[:, 2, 3] += 0.015
    before = t < t_lift
    T[before, 0, 3] += 0.04 * np.sin(np.pi * t[before] / t_lift)
    T[np.argmin(np.abs(t - (t_lift - 0.2))), 2, 3] -= 0.025
    s = np.clip((t - t_lift) / 1.0, 0.0, 1.0)
    T[:, 2, 3] += 0.10 * s * s * (3 - 2 * s)
    return T


def test_the_reference_holds_the_rest_pose_until_the_lift_then_joins_the_parse():
    T_rest = np.eye(4)
    T_rest[:3, 3] = (0.1, -0.05, 0.05)
    t = np.arange(0.0, 3.0, 1 / 15)
    T = _parsed(T_rest, t)
    out = rest_based(t, T, T_rest, lift_threshold=0.005, join_seconds=0.4)
    z = out[:, 2, 3] - T_rest[2, 3]
    on = int(np.argmax(z > 1e-9))
    assert 1.3 <= t[on] <= 1.5  # the onset is the lift's, not the dip's nor the first frame's offset
    assert np.allclose(out[:on], T_rest)  # no drift, no offset, no dip before it
    moved = T @ (np.linalg.inv(T[0]) @ T_rest)
    late = t >= t[on] + 0.4
    assert np.allclose(out[late], moved[late])  # after the join: the parse's motion, moved onto the rest pose
    assert np.allclose(out[on:, 2, 3], moved[on:, 2, 3])  # the height follows the parse from the onset
    step = np.linalg.norm(np.diff(out[:, :3, 3], axis=0), axis=-1)
    assert step.max() < 0.02  # the join is no jump (the parse moves ~1 cm a frame at most here)
    # a reference that never lifts is only moved onto the rest pose
    flat = T.copy()
    flat[:, 2, 3] = T[0, 2, 3]
    still = rest_based(t, flat, T_rest, 0.005, 0.4)
    assert np.allclose(still[0], T_rest) and np.ptp(still[:, 0, 3]) > 0.03


def test_the_grasp_task_reference_is_held_at_rest_unless_turned_off(control_cfg):
    base = can_task(control_cfg)
    ref = base.reference
    t = ref.dt * np.arange(ref.steps)
    T_obj = _parsed(base.T_world_object0, t)
    demo = SimpleNamespace(times=t, T_world_wrist=ref.T_world_wrist, joints=ref.joints, actuators=ref.actuated)
    anchor = control_cfg.anchor.model_copy(update={"closure": False})
    cfg = control_cfg.model_copy(update={"anchor": anchor})
    held = grasp_task(base.robot, demo, T_obj, base.obj, base.scene, base.T_world_object0, cfg).reference
    before = held.dt * np.arange(held.steps) < 1.3  # the task's steps (``hold_seconds`` more than the demo's)
    err = np.linalg.norm(held.T_world_object[before, :3, 3] - base.T_world_object0[:3, 3], axis=-1)
    assert err.max() < 1e-9
    assert held.T_world_object[-1, 2, 3] - base.T_world_object0[2, 3] > 0.09  # it still lifts
    assert not held.contact_expected[: int(np.argmax(t >= 0.5))].any()  # the drift no longer reads as a slide
    raw_cfg = cfg.model_copy(update={"rest_reference": False})
    raw = grasp_task(base.robot, demo, T_obj, base.obj, base.scene, base.T_world_object0, raw_cfg).reference
    err_raw = np.linalg.norm(raw.T_world_object[before, :3, 3] - base.T_world_object0[:3, 3], axis=-1)
    assert err_raw.max() > 0.03
