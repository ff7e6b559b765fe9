"""Round trip, for every robot hand: random robot joints → FK fingertips and wrist → retarget
from a perturbed start → the same fingertips within 2 mm, over 100 random poses."""

import pytest
import roma
import torch

from gen2real.retarget.optimizer import Retargeter, RetargetWeights
from gen2real.robot import INSPIRE_ACTUATED, INSPIRE_COUPLINGS, INSPIRE_RIGHT_MJCF, INSPIRE_TIPS
from gen2real.robot.config import RobotConfig, robot_names
from gen2real.robot.kinematics import HandKinematics


@pytest.fixture(scope="module", params=robot_names())
def kin(request):
    return RobotConfig.load(request.param).build()


def _random_poses(kin, n, seed=0):
    g = torch.Generator().manual_seed(seed)
    dt = torch.float64
    na = len(kin.actuated)
    a = kin.lower + (kin.upper - kin.lower) * torch.rand(n, na, generator=g, dtype=dt)
    R = roma.random_rotmat(n, dtype=dt)
    t = 0.1 * torch.randn(n, 3, generator=g, dtype=dt)
    a0 = (a + 0.3 * torch.randn(n, na, generator=g, dtype=dt)).clamp(kin.lower, kin.upper)
    R0 = roma.rotvec_to_rotmat(0.1 * torch.randn(n, 3, generator=g, dtype=dt)) @ R
    t0 = t + 0.01 * torch.randn(n, 3, generator=g, dtype=dt)
    return a, R, t, a0, R0, t0


def test_round_trip_over_100_random_poses(kin):
    a, R, t, a0, R0, t0 = _random_poses(kin, 100)
    tips = kin.fingertips(a, R, t)
    res = Retargeter(kin, RetargetWeights(joints=0.0))(tips, R, init_actuated=a0, init_wrist_R=R0, init_wrist_t=t0)
    err = (kin.fingertips(res.actuated, res.wrist_R, res.wrist_t) - tips).norm(dim=-1)
    assert err.max() < 0.002, float(err.max())
    assert torch.allclose(res.tip_error, err.mean(-1))
    assert torch.all(res.actuated >= kin.lower) and torch.all(res.actuated <= kin.upper)


def test_round_trip_with_the_wrist_held(kin):
    a, R, t, a0, _, _ = _random_poses(kin, 50, seed=1)
    tips = kin.fingertips(a, R, t)
    res = Retargeter(kin, RetargetWeights(joints=0.0), free_wrist=False)(tips, R, init_actuated=a0, wrist_t=t)
    assert res.tip_error.max() < 0.002
    assert torch.equal(res.wrist_R, R.to(res.wrist_R.dtype))


def test_the_inspire_constants_build_the_configs_kinematics():
    """``gen2real.robot``'s Inspire constants (the benchmarks build from them) are its config's."""
    ours = HandKinematics(INSPIRE_RIGHT_MJCF, "wrist", INSPIRE_ACTUATED, INSPIRE_COUPLINGS, INSPIRE_TIPS)
    cfg = RobotConfig.load("inspire_right").build()
    assert ours.names == cfg.names and ours.tips == cfg.tips
    assert torch.equal(ours.A, cfg.A) and torch.equal(ours.b, cfg.b) and torch.equal(ours.lower, cfg.lower)


def test_fast_rotation_maps_agree_with_roma():
    from gen2real.retarget.optimizer import so3_exp, so3_log_jinv

    g = torch.Generator().manual_seed(2)
    v = torch.cat([1e-7 * torch.randn(5, 3, generator=g), 0.8 * torch.randn(200, 3, generator=g)]).double()
    assert torch.allclose(so3_exp(v), roma.rotvec_to_rotmat(v), atol=1e-12)
    R = roma.rotvec_to_rotmat(v.clamp(-1.4, 1.4))
    phi, Jinv = so3_log_jinv(R)
    assert torch.allclose(phi, roma.rotmat_to_rotvec(R), atol=1e-9)
    big = roma.rotvec_to_rotmat(torch.tensor([[0.0, 0.0, 3.0]], dtype=torch.float64))  # past the fast path
    assert torch.allclose(so3_log_jinv(big)[0], torch.tensor([[0.0, 0.0, 3.0]], dtype=torch.float64))
    # J_l^-1: log(exp(d) R) ≈ log(R) + J_l^-1 d
    d = 1e-6 * torch.randn(205, 3, generator=g, dtype=torch.float64)
    moved = roma.rotmat_to_rotvec(roma.rotvec_to_rotmat(d) @ R)
    assert torch.allclose(moved - phi, (Jinv @ d[..., None])[..., 0], atol=1e-11)


def test_the_wrist_floor_holds_exactly_and_leaves_reachable_poses_alone(kin):
    """A floor under the wrist (``wrist_floor``, the arm's flange clear of the table) holds exactly:
    poses whose wrist is above it still round-trip within 2 mm; those below it rest on it."""
    a, R, t, a0, R0, t0 = _random_poses(kin, 60, seed=3)
    tips = kin.fingertips(a, R, t)
    floor = float(t[:, 2].median())
    free = Retargeter(kin, RetargetWeights(joints=0.0))(tips, R, init_actuated=a0, init_wrist_R=R0, init_wrist_t=t0)
    assert float(free.wrist_t[:, 2].min()) < floor - 0.02  # without it, the wrist goes where the tips lead
    res = Retargeter(kin, RetargetWeights(joints=0.0, wrist_floor=floor))(
        tips, R, init_actuated=a0, init_wrist_R=R0, init_wrist_t=t0
    )
    z = res.wrist_t[:, 2]
    assert float(z.min()) >= floor - 1e-12
    err = (kin.fingertips(res.actuated, res.wrist_R, res.wrist_t) - tips).norm(dim=-1).max(-1).values
    above = t[:, 2] > floor + 0.01
    assert err[above].max() < 0.002, float(err[above].max())
    below = t[:, 2] < floor - 0.01
    on = (z[below] - floor).abs() < 1e-9
    assert on.float().mean() > 0.9, z[below] - floor
    # most tips it could reach only from under the floor are missed (a few hands reach some by turning)
    assert (err[below] > 0.002).float().mean() > 0.8, err[below]
