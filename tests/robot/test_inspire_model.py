"""The project's Inspire MJCF agrees with the dex-urdf model (its actuators and couplings, like
every hand's: tests/robot/test_hand_models.py)."""

import mujoco
import numpy as np
import pytest
import torch

from gen2real.robot import INSPIRE_ACTUATED, INSPIRE_RIGHT_MJCF, INSPIRE_TIPS, coupled_joints

URDF = "inspire_hand/inspire_hand_right.urdf"
RANGES = {"thumb_proximal_yaw_joint": 1.308, "thumb_proximal_pitch_joint": 0.6}


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(INSPIRE_RIGHT_MJCF))


def test_structure(model):
    hinge = [model.joint(i).name for i in range(model.njnt) if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]
    assert len([j for j in hinge if not j.startswith("wrist")]) == 12
    assert model.nu == 6 and model.neq == 6
    assert all(model.site(t).id >= 0 for t in INSPIRE_TIPS)
    assert 0.5 < model.body_mass.sum() < 0.65  # the real hand is about 0.54 kg
    geom_types = {int(model.geom_type[i]) for i in range(model.ngeom)}
    assert mujoco.mjtGeom.mjGEOM_MESH not in geom_types  # primitives only


def test_fingertips_match_the_urdf(model):
    """Fingertip FK within 3 mm of the dex-urdf model over 100 random coupled configurations."""
    import pytorch_kinematics as pk

    from tests.conftest import SHARED

    chain = pk.build_chain_from_urdf((SHARED / "assets" / URDF).read_bytes()).to(dtype=torch.float64)
    names = chain.get_joint_parameter_names()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(100):
        q = coupled_joints({j: rng.uniform(0, RANGES.get(j, 1.47)) for j in INSPIRE_ACTUATED})
        for name, value in q.items():
            data.qpos[model.jnt_qposadr[model.joint(name).id]] = value
        mujoco.mj_kinematics(model, data)
        fk = chain.forward_kinematics(torch.tensor([[q[n] for n in names]], dtype=torch.float64))
        for tip in INSPIRE_TIPS:
            ours = data.site_xpos[model.site(tip).id]
            theirs = fk[tip].get_matrix()[0, :3, 3].numpy()
            worst = max(worst, float(np.linalg.norm(ours - theirs)))
    assert worst < 0.003
