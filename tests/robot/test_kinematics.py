"""pytorch-kinematics on the project's MJCF hands (with the MuJoCo 4 joint-type work-around),
for every robot config."""

import mujoco
import numpy as np
import pytest
import roma
import torch

from gen2real.robot.config import RobotConfig, robot_names


@pytest.mark.parametrize("name", robot_names())
def test_batched_fk_matches_mujoco_with_a_wrist_pose(name):
    robot = RobotConfig.load(name)
    kin = robot.build()
    n, A = 8, len(robot.actuators)
    g = torch.Generator().manual_seed(0)
    a = kin.lower + (kin.upper - kin.lower) * torch.rand(n, A, generator=g, dtype=torch.float64)
    R = roma.random_rotmat(n, dtype=torch.float64)
    t = 0.1 * torch.randn(n, 3, generator=g, dtype=torch.float64)
    tips = kin.fingertips(a, R, t).numpy()
    compiled = (kin.compiled(a) @ R.transpose(-1, -2) + t[:, None]).numpy()
    m = mujoco.MjModel.from_xml_path(str(robot.model_path))
    d = mujoco.MjData(m)
    for i in range(n):
        q = robot.full_joints(a[i].numpy())
        for j, v in zip(robot.joints, q, strict=True):
            d.qpos[m.joint(j).qposadr[0]] = v
        mujoco.mj_kinematics(m, d)
        local = np.stack([d.site_xpos[m.site(s).id] for s in robot.fingertips])  # wrist joints at 0: wrist frame
        expected = local @ R[i].numpy().T + t[i].numpy()
        assert np.abs(tips[i] - expected).max() < 1e-6
        assert np.abs(compiled[i] - expected).max() < 1e-6
    # couplings are linear and exact, in the kinematics' own joint order
    full = kin.full_joints(a).numpy()
    for c in robot.couplings:
        src, fol = kin.names.index(c.source), kin.names.index(c.follower)
        assert np.allclose(full[:, fol], c.multiplier * full[:, src] + c.offset)
