"""Batched retargeting (the paper's kinematic retargeting objective), WORK IN PROGRESS (issue 4):

``J = ||q - q̂||² + λo ||log(R(w) R(ŵ)ᵀ)||² + λa ||j - ĵ||²`` per frame. ``q`` are the robot's
fingertip positions and ``q̂`` the human's (scaled about the wrist by the caller), ``R(w)``
the robot wrist rotation and ``R(ŵ)`` the target one, ``j`` the robot's actuated joints and
``ĵ`` their targets from the human joint angles.

Solver: Levenberg-Marquardt on every frame at once (12 variables a frame: 6 actuated
joints, a wrist rotation correction and the wrist position), Jacobians by ``torch.func``
(vmap of jacfwd) through :class:`~gen2real.robot.compiled.CompiledTips`. The 6 actuated
joints go through a sigmoid onto their ranges, so limits and couplings hold by construction.
Frames that stay above ``tolerance`` are restarted from mid-range joints, then from random ones.

Not yet: the temporal smoothness term, the human→robot joint map, the RobotTrajectory
artifact, flow wiring, and speed (about 10 ms a frame here, from vmap overhead).
"""

from __future__ import annotations

from dataclasses import dataclass

import roma
import torch
from torch.func import jacfwd, vmap

from gen2real.robot.compiled import CompiledTips
from gen2real.robot.kinematics import HandKinematics


@dataclass(frozen=True)
class RetargetWeights:
    orientation: float = 0.1  # sqrt(λo), metres per radian
    joints: float = 0.0  # sqrt(λa), metres per radian
    iterations: int = 30
    restarts: int = 4
    tolerance: float = 0.001  # m mean fingertip error that counts as solved


@dataclass(frozen=True)
class RetargetResult:
    actuated: torch.Tensor  # (T, 6)
    joints: torch.Tensor  # (T, 12) in HandKinematics.names order
    wrist_R: torch.Tensor  # (T, 3, 3)
    wrist_t: torch.Tensor  # (T, 3)
    tip_error: torch.Tensor  # (T,) mean fingertip distance (m)


class Retargeter:
    """Retargets fingertip and wrist targets to a robot hand (see the module docstring)."""

    def __init__(self, kin: HandKinematics, weights: RetargetWeights | None = None):
        self.kin, self.w = kin, weights or RetargetWeights()
        self.tips = CompiledTips(kin.chain_mjcf, kin.root_body, kin.names, kin.tips, kin.dtype)
        lo, hi, A, b = kin.lower, kin.upper, kin.A, kin.b

        def residual(x, tips, R_target, a_target):
            a = lo + (hi - lo) * torch.sigmoid(x[:6])
            R = roma.rotvec_to_rotmat(x[6:9]) @ R_target
            p = self.tips(a @ A.T + b) @ R.T + x[9:12]
            return torch.cat([(p - tips).reshape(-1), self.w.orientation * x[6:9], self.w.joints * (a - a_target)])

        self._r = vmap(residual)
        self._J = vmap(jacfwd(residual))

    def _x0(self, a0: torch.Tensor, t0: torch.Tensor, rot0: torch.Tensor | None = None) -> torch.Tensor:
        lo, hi = self.kin.lower, self.kin.upper
        frac = ((a0 - lo) / (hi - lo)).clamp(0.02, 0.98)  # a start at a limit would saturate the sigmoid
        rot0 = torch.zeros_like(t0) if rot0 is None else rot0
        return torch.cat([torch.log(frac) - torch.log1p(-frac), rot0, t0], dim=1)

    def _lm(self, x, tips, R0, a_target):
        r = self._r(x, tips, R0, a_target)
        cost = (r**2).sum(-1)
        mu = torch.full((len(x),), 1e-3, dtype=x.dtype)
        for _ in range(self.w.iterations):
            J = self._J(x, tips, R0, a_target)
            H = J.transpose(1, 2) @ J
            g = (J.transpose(1, 2) @ r[..., None])[..., 0]
            D = torch.diag_embed(H.diagonal(dim1=1, dim2=2) + 1e-9)
            xn = x - torch.linalg.solve(H + mu[:, None, None] * D, g)
            rn = self._r(xn, tips, R0, a_target)
            cn = (rn**2).sum(-1)
            ok = cn < cost
            x = torch.where(ok[:, None], xn, x)
            r = torch.where(ok[:, None], rn, r)
            cost = torch.where(ok, cn, cost)
            mu = torch.where(ok, mu * 0.3, mu * 10.0).clamp(1e-9, 1e9)
        return x

    def __call__(self, tips, wrist_R, wrist_t, init_actuated=None, joint_targets=None, seed: int = 0,
                 init_wrist_R=None, init_wrist_t=None):  # fmt: skip
        """Retarget T frames: ``tips`` (T, n_tips, 3), target wrist ``wrist_R`` (T, 3, 3) and
        ``wrist_t`` (T, 3); warm starts ``init_actuated`` (T, 6), ``init_wrist_R``, ``init_wrist_t``
        (default: the targets)."""
        kin, dt = self.kin, self.kin.dtype
        T = tips.shape[0]
        tips, R0, t0 = tips.to(dt), wrist_R.to(dt), wrist_t.to(dt)
        mid = ((kin.lower + kin.upper) / 2).expand(T, -1)
        a0 = init_actuated.to(dt) if init_actuated is not None else mid
        a_target = joint_targets.to(dt) if joint_targets is not None else mid
        rot0 = None if init_wrist_R is None else roma.rotmat_to_rotvec(init_wrist_R.to(dt) @ R0.transpose(-1, -2))
        if init_wrist_t is not None:
            t0 = init_wrist_t.to(dt)
        x = self._lm(self._x0(a0, t0, rot0), tips, R0, a_target)
        gen = torch.Generator().manual_seed(seed)
        for k in range(self.w.restarts):
            err = self._errors(x, tips, R0)
            bad = err > self.w.tolerance
            if not bad.any():
                break
            n = int(bad.sum())
            start = (
                mid[:n] if k == 0 else kin.lower + (kin.upper - kin.lower) * torch.rand(n, 6, generator=gen, dtype=dt)
            )
            xb = self._lm(self._x0(start, t0[bad]), tips[bad], R0[bad], a_target[bad])
            better = self._errors(xb, tips[bad], R0[bad]) < err[bad]
            idx = torch.nonzero(bad).flatten()[better]
            x[idx] = xb[better]
        a = kin.lower + (kin.upper - kin.lower) * torch.sigmoid(x[:, :6])
        R = roma.rotvec_to_rotmat(x[:, 6:9]) @ R0
        return RetargetResult(a, kin.full_joints(a), R, x[:, 9:12], self._errors(x, tips, R0))

    def _errors(self, x, tips, R0) -> torch.Tensor:
        kin = self.kin
        a = kin.lower + (kin.upper - kin.lower) * torch.sigmoid(x[:, :6])
        R = roma.rotvec_to_rotmat(x[:, 6:9]) @ R0
        p = self.tips(kin.full_joints(a)) @ R.transpose(-1, -2) + x[:, None, 9:12]
        return (p - tips).norm(dim=-1).mean(-1)
