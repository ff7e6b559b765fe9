"""Batched retargeting (the paper's kinematic retargeting objective). WORK IN PROGRESS (issue 4):
on a robot→robot round trip it reaches a median fingertip error of 0.7 mm but not yet the
2 mm bound on every pose, and it is slow (joint L-BFGS over all frames through
pytorch-kinematics' generic FK); it is to become a batched per-frame Levenberg-Marquardt on a
compiled chain. Not wired into the flow yet.


``J = ||q - q̂||² + λo ||log(R(w) R(ŵ)ᵀ)||² + λa ||j - ĵ||²`` per frame, plus a temporal
smoothness term, solved for all frames at once. ``q`` are the robot's fingertip positions and
``q̂`` the human's, scaled about the wrist by the human-to-robot hand scale; ``R(w)`` the
robot wrist rotation and ``R(ŵ)`` the human one (mapped into the robot's wrist convention);
``j`` the robot's actuated joints and ``ĵ`` their targets from the human joint angles.

The 6 actuated joints are the variables (the couplings then hold exactly) and are kept
inside their limits by a sigmoid parametrization, so limits and couplings are never
violated by construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import roma
import torch

from gen2real.robot.kinematics import HandKinematics


@dataclass(frozen=True)
class RetargetWeights:
    orientation: float = 0.01  # λo (m² per rad²)
    joints: float = 0.0  # λa
    smooth: float = 1e-3
    iterations: int = 60
    restarts: int = 8


@dataclass(frozen=True)
class RetargetResult:
    actuated: torch.Tensor  # (T, 6)
    joints: torch.Tensor  # (T, 12)
    wrist_R: torch.Tensor  # (T, 3, 3)
    wrist_t: torch.Tensor  # (T, 3)
    tip_error: torch.Tensor  # (T,) mean fingertip distance (m)


def _logit(x: torch.Tensor) -> torch.Tensor:
    x = x.clamp(0.02, 0.98)  # a start at a limit would saturate the sigmoid and never move
    return torch.log(x) - torch.log1p(-x)


def retarget(
    kin: HandKinematics,
    tips: torch.Tensor,
    wrist_R: torch.Tensor,
    wrist_t: torch.Tensor,
    init_actuated: torch.Tensor | None = None,
    joint_targets: torch.Tensor | None = None,
    weights: RetargetWeights | None = None,
) -> RetargetResult:
    """Retarget T frames at once.

    Args:
        tips: (T, n_tips, 3) target fingertips (world, already scaled about the wrist).
        wrist_R, wrist_t: (T, 3, 3), (T, 3) target wrist pose in the robot's wrist convention;
            also the warm start of the wrist variables.
        init_actuated: (T, 6) warm start of the joints (default: mid-range).
        joint_targets: (T, 6) targets ĵ for the joint-similarity term.
    """
    w = weights or RetargetWeights()
    dt = kin.dtype
    T = tips.shape[0]
    lo, hi = kin.lower, kin.upper
    a0 = init_actuated if init_actuated is not None else (lo + hi)[None].expand(T, -1) / 2
    a_raw = _logit((a0.to(dt) - lo) / (hi - lo)).clone().requires_grad_(True)
    rot = torch.zeros((T, 3), dtype=dt, requires_grad=True)  # wrist correction, axis-angle
    trans = wrist_t.to(dt).clone().requires_grad_(True)
    R_target = wrist_R.to(dt)
    tips = tips.to(dt)

    def actuated():
        return lo + (hi - lo) * torch.sigmoid(a_raw)

    def loss():
        a = actuated()
        R = roma.rotvec_to_rotmat(rot) @ R_target
        q = kin.fingertips(a, R, trans)
        e = ((q - tips) ** 2).sum(-1).sum(-1)
        e = e + w.orientation * (rot**2).sum(-1)  # = ||log(R R̂ᵀ)||²
        if joint_targets is not None and w.joints > 0:
            e = e + w.joints * ((a - joint_targets.to(dt)) ** 2).sum(-1)
        total = e.sum()
        if T > 1 and w.smooth > 0:
            total = total + w.smooth * (((a[1:] - a[:-1]) ** 2).sum() + 100.0 * ((trans[1:] - trans[:-1]) ** 2).sum())
        return total

    opt = torch.optim.LBFGS([a_raw, rot, trans], lr=1.0, max_iter=w.iterations, line_search_fn="strong_wolfe",
                            tolerance_grad=1e-12, tolerance_change=1e-14)  # fmt: skip

    def closure():
        opt.zero_grad()
        value = loss()
        value.backward()
        return value

    for _ in range(w.restarts):  # L-BFGS stops early on a bad line search: give it fresh starts
        opt.step(closure)
    with torch.no_grad():
        a = actuated()
        R = roma.rotvec_to_rotmat(rot) @ R_target
        q = kin.fingertips(a, R, trans)
        err = (q - tips).norm(dim=-1).mean(-1)
    return RetargetResult(a, kin.full_joints(a), R, trans.detach(), err)
