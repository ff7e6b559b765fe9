"""Robot configs: the Inspire YAML validates against its model and builds its kinematics."""

import mujoco
import numpy as np
import pytest

from gen2real.errors import ConfigError
from gen2real.robot import INSPIRE_ACTUATED, INSPIRE_COUPLINGS
from gen2real.robot.config import RobotConfig


def test_inspire_config_builds_and_matches_the_model_constants():
    cfg = RobotConfig.load("inspire_right")
    assert cfg.actuated == INSPIRE_ACTUATED
    assert cfg.couplings_by_source() == INSPIRE_COUPLINGS
    kin = cfg.build()
    assert len(kin.names) == 12 and kin.tips == tuple(cfg.fingertips)


def test_wrist_convention_matches_the_hand_geometry():
    """The configured human-wrist axes agree (within 10°) with the model: x toward the middle
    finger, z out of the back of the hand (away from where the fingers curl), y toward the thumb."""
    cfg = RobotConfig.load("inspire_right")
    m = mujoco.MjModel.from_xml_path(str(cfg.model_path))
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    base = d.xpos[m.body("middle_proximal").id].copy()
    tip0 = d.site_xpos[m.site("middle_tip").id].copy()
    d.qpos[m.jnt_qposadr[m.joint("middle_proximal_joint").id]] = 1.0
    mujoco.mj_kinematics(m, d)
    flex = d.site_xpos[m.site("middle_tip").id] - tip0
    x = base / np.linalg.norm(base)
    z = -(flex - (flex @ x) * x)
    z /= np.linalg.norm(z)
    C = np.asarray(cfg.human_wrist_axes_in_robot)
    assert np.degrees(np.arccos(np.clip(C[:, 0] @ x, -1, 1))) < 10
    assert np.degrees(np.arccos(np.clip(C[:, 2] @ z, -1, 1))) < 10
    d.qpos[:] = 0
    mujoco.mj_kinematics(m, d)
    assert d.xpos[m.body("thumb_proximal_base").id] @ C[:, 1] > 0  # the thumb is on +y


def test_bad_configs_are_clear_errors(tmp_path):
    good = RobotConfig.load("inspire_right").model_dump(exclude={"source"})
    with pytest.raises(ConfigError, match=r"no robot config 'shadow'.*inspire_right"):
        RobotConfig.load("shadow")
    bad = dict(good, fingertips={"thumb_tip": "thumb_nail"})
    import yaml

    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(bad))
    with pytest.raises(ConfigError, match="thumb_nail"):
        RobotConfig.load(p)
    bad = dict(good, model="missing.xml")
    p.write_text(yaml.safe_dump(bad))
    with pytest.raises(ConfigError, match="not found"):
        RobotConfig.load(p)
    for field, value, message in (("closing_actuators", ["thumb_roll"], "thumb_roll"),
                                  ("opposition_actuator", "thumb_twist", "thumb_twist"),
                                  ("keypoints", {"index_nail": "index_pip"}, "index_nail"),
                                  ("keypoints", {"index_proximal": "index_knuckle"}, "index_knuckle")):  # fmt: skip
        p.write_text(yaml.safe_dump(dict(good, **{field: value})))
        with pytest.raises(ConfigError, match=message):
            RobotConfig.load(p)


def test_a_hand_from_a_urdf_goes_through_the_same_code(tmp_path):
    """Bring your own hand: the dex-urdf Inspire URDF plus a YAML, through the same loader and
    kinematics, gives the same fingertips as the project's MJCF."""
    import torch
    import yaml

    from tests.conftest import SHARED

    ours = RobotConfig.load("inspire_right")
    data = ours.model_dump(exclude={"source"})
    data.update(name="dex_urdf_inspire", model=str(SHARED / "assets/inspire_hand/inspire_hand_right.urdf"),
                wrist_body="base")  # fmt: skip
    p = tmp_path / "dex.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    theirs = RobotConfig.load(p)
    k1, k2 = ours.build(), theirs.build()
    assert torch.allclose(k1.lower, k2.lower) and torch.allclose(k1.upper, k2.upper)
    a = k1.lower + (k1.upper - k1.lower) * torch.rand(20, 6, generator=torch.Generator().manual_seed(1), dtype=k1.dtype)
    assert (k1.fingertips(a) - k2.fingertips(a)).abs().max() < 1e-6
    # and it retargets through the same stage code, to the same solution
    from gen2real.config import load_config
    from gen2real.retarget.pipeline import retarget_hand
    from tests.retarget.test_pipeline import _human

    cfg = load_config("quick").retarget
    human = _human(T=10)
    o1, o2 = retarget_hand(*human, ours, cfg, kin=k1), retarget_hand(*human, theirs, cfg, kin=k2)
    assert abs(o1.metrics["tip_error_mm_mean"] - o2.metrics["tip_error_mm_mean"]) < 0.01
    assert o2.metrics["joint_limit_violation_rad_max"] == 0.0
