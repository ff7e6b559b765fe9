"""Each reward term and each success criterion on hand-made states."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gen2real.config.schema import RewardConfig, SuccessConfig
from gen2real.control import reward as rw
from gen2real.control.success import step_errors

pytestmark = pytest.mark.smoke

CFG = RewardConfig()


def _T(pos=(0, 0, 0), rotvec=(0, 0, 0)):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = pos
    return T


def test_object_following():
    ref = _T((0.1, 0.0, 0.05))
    assert rw.object_following(ref, ref, np.zeros(6), np.zeros(6), CFG) == pytest.approx(1.0)
    off = _T((0.11, 0.0, 0.05))  # 1 cm away
    assert rw.object_following(off, ref, np.zeros(6), np.zeros(6), CFG) == pytest.approx(math.exp(-40 * 0.01))
    turned = _T((0.1, 0.0, 0.05), (0, 0, 0.2))
    assert rw.object_following(turned, ref, np.zeros(6), np.zeros(6), CFG) == pytest.approx(math.exp(-2 * 0.2))
    v = np.array([0.1, 0, 0, 0, 0, 0])
    assert rw.object_following(ref, ref, v, np.zeros(6), CFG) == pytest.approx(math.exp(-2 * 0.1))


def test_wrist_tracking():
    ref = _T((0.0, 0.0, 0.2), (0.3, 0, 0))
    assert rw.wrist_tracking(ref, ref, np.zeros(6), np.zeros(6), CFG) == pytest.approx(1.0)
    both = _T((0.0, 0.02, 0.2), (0.4, 0, 0))
    assert rw.wrist_tracking(both, ref, np.zeros(6), np.zeros(6), CFG) == pytest.approx(math.exp(-30 * 0.02 - 2 * 0.1))


def test_finger_joints():
    q = np.zeros(12)
    assert rw.finger_joints(q, q, q, q, CFG) == pytest.approx(1.0)
    q2 = q.copy()
    q2[:6] = 0.2  # mean |error| 0.1 rad
    assert rw.finger_joints(q2, q, q, q, CFG) == pytest.approx(math.exp(-3 * 0.1))
    qd = np.full(12, 1.0)
    assert rw.finger_joints(q, q, qd, q, CFG) == pytest.approx(math.exp(-0.1 * 1.0))


def test_contact():
    f = np.array([0.0, 0.5, 1.0, 0.1, 3.0])  # three above 0.2 N
    assert rw.contact(f, True, CFG) == pytest.approx(0.6)
    assert rw.contact(f, False, CFG) == 0.0


def test_total_is_the_weighted_sum():
    terms = {"object": 0.5, "wrist": 1.0, "finger": 0.25, "contact": 0.4}
    assert rw.total(terms, CFG) == pytest.approx(0.5 + 0.3 + 0.3 * 0.25 + 0.3 * 0.4)


def test_success_criteria_thresholds():
    cfg = SuccessConfig()
    ref = _T((0.0, 0.0, 0.1))
    links, tips = np.zeros((12, 3)), np.zeros((5, 3))
    ok = step_errors(_T((0.029, 0, 0.1), (0, 0, math.radians(29))), ref, links, links, tips, tips)
    assert all(ok.passes(cfg).values())
    assert ok.rotation_deg == pytest.approx(29.0) and ok.translation_m == pytest.approx(0.029)
    bad = step_errors(_T((0.031, 0, 0.1), (0, 0, math.radians(31))), ref, links, links, tips, tips)
    assert bad.passes(cfg) == {"rotation": False, "translation": False, "joint_position": True,
                               "fingertip_position": True}  # fmt: skip
    far_links = links.copy()
    far_links[:6] += [0.17, 0, 0]  # mean 8.5 cm over 12 links
    far_tips = tips + np.array([0.0, 0.061, 0.0])
    e = step_errors(ref, ref, far_links, links, far_tips, tips)
    assert e.joint_position_m == pytest.approx(0.085) and e.fingertip_position_m == pytest.approx(0.061)
    assert e.passes(cfg) == {"rotation": True, "translation": True, "joint_position": False,
                             "fingertip_position": False}  # fmt: skip
