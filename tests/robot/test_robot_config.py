"""Robot configs: each YAML validates against its model, builds its kinematics and states its
wrist convention; bad configs are clear errors."""

import mujoco
import numpy as np
import pytest

from gen2real.errors import ConfigError
from gen2real.robot import INSPIRE_ACTUATED, INSPIRE_COUPLINGS
from gen2real.robot.config import RobotConfig, robot_names


def test_inspire_config_builds_and_matches_the_model_constants():
    cfg = RobotConfig.load("inspire_right")
    assert cfg.actuated == INSPIRE_ACTUATED
    assert cfg.couplings_by_source() == INSPIRE_COUPLINGS
    kin = cfg.build()
    assert len(kin.names) == 12 and kin.tips == tuple(cfg.fingertips)


def _finger(m, robot, human_tip: str):
    """The chain of the robot fingertip mapped to ``human_tip``: its base body (the jointed body
    nearest the palm), its tip site, and the actuated joints on it."""
    site = next(s for s, h in robot.fingertips.items() if h == human_tip)
    b, chain = int(m.site(site).bodyid[0]), []
    while m.body(b).name != robot.wrist_body:
        chain.append(b)
        b = int(m.body_parentid[b])
    jointed = [b for b in chain if m.body_jntnum[b] > 0]
    joints = {m.joint(int(m.body_jntadr[b])).name for b in jointed}
    return jointed[-1], site, [j for j in robot.actuated if j in joints]


@pytest.mark.parametrize("name", robot_names())
def test_wrist_convention_matches_the_hand_geometry(name):
    """The configured human-wrist axes agree (within 10°) with the model: x toward the middle
    finger, z out of the back of the hand (away from where the fingers curl), y toward the thumb."""
    cfg = RobotConfig.load(name)
    m = mujoco.MjModel.from_xml_path(str(cfg.model_path))
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    base_body, tip, actuated = _finger(m, cfg, "middle_tip")
    base = d.xpos[base_body].copy()
    tip0 = d.site_xpos[m.site(tip).id].copy()
    a = np.zeros(len(cfg.actuated))
    a[[cfg.actuated.index(j) for j in actuated]] = 0.6  # the middle finger half closed, couplings applied
    for j, v in zip(cfg.joints, cfg.full_joints(a), strict=True):
        d.qpos[m.joint(j).qposadr[0]] = v
    mujoco.mj_kinematics(m, d)
    flex = d.site_xpos[m.site(tip).id] - tip0
    x = base / np.linalg.norm(base)
    z = -(flex - (flex @ x) * x)
    z /= np.linalg.norm(z)
    C = np.asarray(cfg.human_wrist_axes_in_robot)
    assert np.degrees(np.arccos(np.clip(C[:, 0] @ x, -1, 1))) < 10
    assert np.degrees(np.arccos(np.clip(C[:, 2] @ z, -1, 1))) < 10
    d.qpos[:] = 0
    mujoco.mj_kinematics(m, d)
    assert d.xpos[_finger(m, cfg, "thumb_tip")[0]] @ C[:, 1] > 0  # the thumb is on +y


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
    o1, o2 = retarget_hand(human, ours, cfg, kin=k1), retarget_hand(human, theirs, cfg, kin=k2)
    assert abs(o1.metrics["tip_error_mm_mean"] - o2.metrics["tip_error_mm_mean"]) < 0.01
    assert o2.metrics["joint_limit_violation_rad_max"] == 0.0


@pytest.mark.parametrize("name", robot_names())
def test_every_hand_can_be_simulated(name):
    RobotConfig.load(name).check_simulation()


def test_a_hand_the_environment_cannot_drive_is_a_clear_error(tmp_path):
    """Checked before any stage runs (a hand that retargets but cannot be simulated used to fail
    only in the control stage)."""
    import yaml

    src = RobotConfig.load("tri_right")
    xml = src.model_path.read_text()
    data = src.model_dump(exclude={"source"})
    cases = (
        (xml.replace('<joint name="wrist_rz" class="tri_wrist" type="hinge" axis="0 0 1"/>', ""), r"wrist_rz"),
        (xml.replace('<position name="index" class="tri"', '<position name="index_finger" class="tri"'),
         r"actuator 'index' is not in .*index_finger"),
        (xml.replace('name="index" class="tri" joint="index_proximal_joint"',
                     'name="index" class="tri" joint="index_distal_joint"'), r"drives 'index_distal_joint'"),
    )  # fmt: skip
    for i, (text, message) in enumerate(cases):
        assert text != xml
        (tmp_path / f"hand{i}.xml").write_text(text)
        p = tmp_path / f"hand{i}.yaml"
        p.write_text(yaml.safe_dump(dict(data, model=f"hand{i}.xml")))
        with pytest.raises(ConfigError, match=message):
            RobotConfig.load(p).check_simulation()
    urdf = tmp_path / "hand.urdf"
    p = tmp_path / "urdf.yaml"
    p.write_text(yaml.safe_dump(dict(data, model="hand.urdf")))
    cfg = RobotConfig.model_validate({**dict(data, model="hand.urdf"), "source": str(p)})  # no URDF file needed
    assert cfg.model_path == urdf
    with pytest.raises(ConfigError, match=r"needs an MJCF hand .* is a URDF"):
        cfg.check_simulation()
