"""pytorch-kinematics on the project's MJCF (with the MuJoCo 4 joint-type work-around)."""

import mujoco
import numpy as np
import roma
import torch

from gen2real.robot import INSPIRE_ACTUATED, INSPIRE_COUPLINGS, INSPIRE_RIGHT_MJCF, INSPIRE_TIPS, coupled_joints
from gen2real.robot.kinematics import HandKinematics


def test_batched_fk_matches_mujoco_with_a_wrist_pose():
    kin = HandKinematics(INSPIRE_RIGHT_MJCF, "wrist", INSPIRE_ACTUATED, INSPIRE_COUPLINGS, INSPIRE_TIPS)
    assert len(kin.names) == 12 and torch.all(kin.upper > kin.lower)
    g = torch.Generator().manual_seed(0)
    a = kin.lower + (kin.upper - kin.lower) * torch.rand(8, 6, generator=g, dtype=torch.float64)
    R = roma.random_rotmat(8, dtype=torch.float64)
    t = 0.1 * torch.randn(8, 3, generator=g, dtype=torch.float64)
    tips = kin.fingertips(a, R, t).numpy()
    m = mujoco.MjModel.from_xml_path(str(INSPIRE_RIGHT_MJCF))
    d = mujoco.MjData(m)
    for i in range(8):
        q = coupled_joints(dict(zip(INSPIRE_ACTUATED, a[i].tolist(), strict=True)))
        for name, v in q.items():
            d.qpos[m.jnt_qposadr[m.joint(name).id]] = v
        mujoco.mj_kinematics(m, d)
        local = np.stack([d.site_xpos[m.site(s).id] for s in INSPIRE_TIPS])  # wrist joints at 0: wrist frame
        expected = local @ R[i].numpy().T + t[i].numpy()
        assert np.abs(tips[i] - expected).max() < 1e-6
    # couplings are linear and exact
    full = kin.full_joints(a)
    idx = kin.names.index("index_intermediate_joint")
    assert torch.allclose(full[:, idx], 1.06399 * a[:, 2] - 0.04545)
