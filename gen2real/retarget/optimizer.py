"""Batched kinematic retargeting: the paper's objective, solved for every frame at once.

Per frame ``t`` the cost is the paper's

    J_t = Σ_k ||p_k(a_t, R_t, x_t) - p̂_k||²  +  λo ||log(R_t R̂_tᵀ)||²  +  λa ||a_t - â_t||²

(fingertip positions ``p_k`` against the human's scaled fingertips ``p̂_k``; wrist rotation
against the human wrist expressed in the robot's wrist convention; actuated joints against
their targets from the human joint angles through the robot config's joint map) plus a
temporal smoothness term ``λs Σ_{t' ∈ {t-1, t+1}} (||a_t - a_t'||² + ||x_t - x_t'||² +
||log(R_t R_t'ᵀ)||²)``, optionally ``λx ||x_t - x̂_t||²`` (the wrist position against the
human wrist's: the fingertip term alone lets the solver put the wrist wherever the tips fit
best, on the Inspire 4 cm behind the human's) and, when the robot config names finger-shape
keypoints (robot link frames ↔ human MCP / PIP / IP joints), ``λk Σ_m ||p_m - p̂_m||²`` over
them: the fingertips alone leave the finger links and the palm free, and on a hand whose palm
is longer than the human's the solver then reaches the human's fingertips with the palm
centimetres from the object and the links through it. The weights in the config are the square roots (``orientation`` in
metres per radian, ``joints`` metres per radian, ``smooth`` per radian and dimensionless
for the wrist position, ``position`` dimensionless), so every residual reads in metres.

Variables per frame: the robot's ``A`` **actuated** joints (its config's actuators: 6 on the
Inspire, 4 on ``tri_right``), the wrist rotation (a left-multiplied increment on SO(3)) and the
wrist position. Optimizing the actuated
joints, with the followers given by the linear couplings, makes every configuration one the
real hand can execute: the couplings hold exactly and no penalty weight needs tuning. The
actuated joints are kept in ``[lo, hi]``, the range that keeps every follower inside its own
limits too, by projection: each step is clipped to the box, and a joint resting on a bound
whose gradient points outward leaves that step's system (an active set), so joint limits
hold exactly as well. The wrist's height has a floor the same way (``wrist_floor``, world z):
the hand's wrist is where an arm's flange meets it, and a demonstration whose wrist skims the
table (a side grasp of a box) would put the flange link in the table top. (A sigmoid
reparametrization saturates: a Gauss–Newton step from near a limit lands where its derivative
is 0 and the joint never moves again.)

Solver: Levenberg–Marquardt, all frames batched in torch, with analytic Jacobians
(:class:`~gen2real.robot.compiled.CompiledTips`; the rotation residuals use the inverse left
Jacobian of SO(3)). The smoothness term couples neighbouring frames; each iteration solves
every frame's ``(A + 6)²`` system (12×12 on the Inspire) with its neighbours held at their
current values (block Jacobi).
The coupled system is block diagonally dominant, so the iteration converges to the joint
minimum; each frame's step is accepted only if it lowers that frame's cost, and the loop
stops once no frame's cost still falls by more than ``rtol`` of itself. Start: the joint-map
targets, the target wrist rotation and the least-squares wrist position for them. A frame
left much worse than its trajectory (above both ``tolerance`` and ``outlier_factor`` × the
median error: a local minimum; targets a hand cannot reach leave every frame above any
absolute tolerance) is restarted from mid-range joints and keeps the better result.

Speed: every op here is on tensors of a few thousand numbers, so the cost is per-op
overhead; the solver runs with one intra-op thread, the compiled chain keeps the FK and
Jacobian to ~40 ops, and the SO(3) maps are closed forms (``gen2real bench`` has figures).
"""

from __future__ import annotations

from dataclasses import dataclass

import roma
import torch

from gen2real.robot.compiled import _skew
from gen2real.robot.kinematics import HandKinematics
from gen2real.threads import limited


@dataclass(frozen=True)
class RetargetWeights:
    """Square roots of the objective's weights (see the module docstring) and solver knobs."""

    orientation: float = 0.05
    joints: float = 0.005
    position: float = 0.0
    shape: float = 0.0
    smooth: float = 0.0
    iterations: int = 25
    restarts: int = 1
    tolerance: float = 0.002
    rtol: float = 1e-6
    outlier_factor: float = 1.5
    wrist_floor: float | None = None  # m, the wrist position's lowest world z (None: no floor)


@dataclass(frozen=True)
class RetargetResult:
    actuated: torch.Tensor  # (T, n_a): n_a = the hand's actuated joints
    joints: torch.Tensor  # (T, n_joints) in HandKinematics.names order
    wrist_R: torch.Tensor  # (T, 3, 3)
    wrist_t: torch.Tensor  # (T, 3)
    tips: torch.Tensor  # (T, K, 3) world
    tip_error: torch.Tensor  # (T,) mean fingertip distance (m)
    iterations: int


#: beyond this angle (rad) the fast log map hands over to roma (its (R - Rᵀ) / 2 sin θ loses
#: precision as θ nears π)
_FAST_LOG_MAX = 2.5


def so3_exp(v: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula for (..., 3) rotation vectors, with its small-angle series; a few
    fused ops where ``roma.rotvec_to_rotmat`` takes ~10x longer on this loop's tiny batches
    (tests/retarget/test_roundtrip.py checks the two agree)."""
    th2 = (v * v).sum(-1)[..., None, None]
    small = th2 < 1e-8
    th = torch.sqrt(torch.where(small, torch.ones_like(th2), th2))
    a = torch.where(small, 1.0 - th2 / 6.0, torch.sin(th) / th)
    b = torch.where(small, 0.5 - th2 / 24.0, (1.0 - torch.cos(th)) / (th * th))
    K = _skew(v)
    return torch.eye(3, dtype=v.dtype) + a * K + b * (K @ K)


def so3_log_jinv(R: torch.Tensor, jacobian: bool = True) -> tuple[torch.Tensor, torch.Tensor | None]:
    """``φ = log(R)`` (..., 3) and the inverse left Jacobian ``J_l⁻¹(φ)`` (..., 3, 3), with
    ``log(exp(δ) R) ≈ φ + J_l⁻¹(φ) δ`` for small ``δ``. Angles up to 2.5 rad by the closed form
    (the residuals here are small rotations); any larger angle in the batch goes to roma."""
    c = ((R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0) * 0.5).clamp(-1.0, 1.0)
    th = torch.arccos(c)[..., None]
    if bool((th > _FAST_LOG_MAX).any()):
        phi = roma.rotmat_to_rotvec(R)
        th = phi.norm(dim=-1, keepdim=True)
    else:
        w = torch.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
        small = th < 1e-6
        ths = torch.where(small, torch.ones_like(th), th)
        phi = w * torch.where(small, 0.5 + th * th / 12.0, ths / (2.0 * torch.sin(ths)))
    if not jacobian:
        return phi, None
    th = th[..., None]
    small = th < 1e-4
    ths = torch.where(small, torch.ones_like(th), th)
    coef = torch.where(small, torch.full_like(th, 1.0 / 12.0),
                       1.0 / ths**2 - (1.0 + torch.cos(ths)) / (2.0 * ths * torch.sin(ths)))  # fmt: skip
    P = _skew(phi)
    return phi, torch.eye(3, dtype=R.dtype) - 0.5 * P + coef * (P @ P)


class Retargeter:
    """Retargets fingertip and wrist targets to a robot hand (see the module docstring).

    Args:
        kin: the hand's kinematics.
        weights: objective weights and solver settings.
        free_wrist: optimize the wrist pose (default); ``False`` holds it at the target and
            solves the hand joints only (what dex-retargeting's position optimizer does).
    """

    def __init__(self, kin: HandKinematics, weights: RetargetWeights | None = None, free_wrist: bool = True,
                 keypoint_frames: tuple[str, ...] = ()):  # fmt: skip
        self.kin, self.w, self.free_wrist = kin, weights or RetargetWeights(), free_wrist
        self.K = len(kin.tips)
        self.keypoint_frames = tuple(keypoint_frames) if self.w.shape > 0 else ()
        if self.keypoint_frames:  # fingertips and finger-shape keypoints, one compiled chain
            from gen2real.robot.compiled import CompiledTips

            self.tips_fn = CompiledTips(kin.chain, kin.tips + self.keypoint_frames, kin.A, kin.b, kin.dtype)
        else:
            self.tips_fn = kin.compiled
        pw = [1.0] * self.K + [self.w.shape] * len(self.keypoint_frames)
        self._pw = torch.tensor(pw, dtype=kin.dtype)[:, None]  # (K + M, 1) residual weights
        self.na = len(kin.actuated)
        self.n = self.na + (6 if free_wrist else 0)

    def _u(self, a: torch.Tensor) -> torch.Tensor:
        return a.clamp(self.kin.lower, self.kin.upper)

    # -- residuals ------------------------------------------------------------------------------
    def _data(self, u, R, x, target):
        """Residuals and Jacobian of the per-frame terms (tips, orientation, joints)."""
        T, na, w = u.shape[0], self.na, self.w
        a = u  # the actuated joints themselves: limits hold by projection
        eye_a = torch.ones_like(u)
        pl, Jl = self.tips_fn(a, jacobian=True)  # (T, K, 3), (T, K, 3, na)
        pw = self._pw
        if not self.free_wrist:  # residuals in the wrist frame: the same norms, no rotation per step
            r = [(pw * (pl - target["tips_local"])).reshape(T, -1)]
            rows = [(pw[..., None] * Jl).reshape(T, -1, na)]
            if w.joints > 0:
                r.append(w.joints * (a - target["joints"]))
                rows.append(torch.diag_embed(w.joints * eye_a))
            return torch.cat(r, dim=1), torch.cat(rows, dim=1), None
        Rp = pl @ R.transpose(-1, -2)  # (T, K, 3) rotated, wrist at origin
        p = Rp + x[:, None]
        K = p.shape[1]
        r = [(pw * (p - target["tips"])).reshape(T, 3 * K)]
        Ja = (R[:, None] @ Jl).reshape(T, 3 * K, na)
        rows = [Ja]
        if self.free_wrist:
            eye = torch.eye(3, dtype=u.dtype).expand(T, K, 3, 3)
            blk = torch.cat([Ja, (-_skew(Rp)).reshape(T, 3 * K, 3), eye.reshape(T, 3 * K, 3)], dim=-1)
            rows = [blk * pw.repeat_interleave(3, 0)]
            phi, Jinv = so3_log_jinv(R @ target["R"].transpose(-1, -2))
            r.append(w.orientation * phi)
            z = torch.zeros(T, 3, na, dtype=u.dtype)
            rows.append(torch.cat([z, w.orientation * Jinv, torch.zeros(T, 3, 3, dtype=u.dtype)], dim=-1))
            if w.position > 0:  # the wrist position pulled toward the human's
                r.append(w.position * (x - target["t"]))
                eye3 = torch.eye(3, dtype=u.dtype).expand(T, 3, 3)
                rows.append(torch.cat([z, torch.zeros(T, 3, 3, dtype=u.dtype), w.position * eye3], dim=-1))
        if w.joints > 0:
            r.append(w.joints * (a - target["joints"]))
            Jj = torch.diag_embed(w.joints * eye_a)
            rows.append(torch.cat([Jj, torch.zeros(T, na, self.n - na, dtype=u.dtype)], dim=-1))
        return torch.cat(r, dim=1), torch.cat(rows, dim=1), p

    def _smooth_cost(self, u, R, x, nb) -> torch.Tensor:
        """(T,) the smoothness term's value against fixed neighbours ``nb`` (no Jacobian)."""
        ws2 = self.w.smooth**2
        total = torch.zeros(u.shape[0], dtype=u.dtype)
        for a_n, R_n, x_n, m in nb:
            c = ((u - a_n) ** 2).sum(-1)
            if self.free_wrist:
                phi, _ = so3_log_jinv(R @ R_n.transpose(-1, -2), jacobian=False)
                c = c + (phi**2).sum(-1) + ((x - x_n) ** 2).sum(-1)
            total = total + ws2 * m * c
        return total

    def _smooth(self, u, R, x, nb):
        """Residuals and Jacobian of the smoothness term against fixed neighbours ``nb``."""
        ws = self.w.smooth
        a = u  # the actuated joints themselves: limits hold by projection
        eye_a = torch.ones_like(u)
        T, na = u.shape[0], self.na
        r, rows = [], []
        for a_n, R_n, x_n, m in nb:  # previous and next frame, with a mask for the ends
            m = m[:, None]
            r.append(ws * m * (a - a_n))
            blk = [torch.diag_embed(ws * m * eye_a)]
            if self.free_wrist:
                blk.append(torch.zeros(T, na, 6, dtype=u.dtype))
            rows.append(torch.cat(blk, dim=-1))
            if self.free_wrist:
                phi, Jinv = so3_log_jinv(R @ R_n.transpose(-1, -2))
                r += [ws * m * phi, ws * m * (x - x_n)]
                z3 = torch.zeros(T, 3, 3, dtype=u.dtype)
                eye = torch.eye(3, dtype=u.dtype).expand(T, 3, 3)
                rows.append(torch.cat([torch.zeros(T, 3, na, dtype=u.dtype), ws * m[..., None] * Jinv, z3], -1))
                rows.append(torch.cat([torch.zeros(T, 3, na, dtype=u.dtype), z3, ws * m[..., None] * eye], -1))
        return torch.cat(r, dim=1), torch.cat(rows, dim=1)

    def _neighbours(self, u, R, x):
        a = u
        T = u.shape[0]
        ones = torch.ones(T, dtype=u.dtype)
        first, last = ones.clone(), ones.clone()
        first[0], last[-1] = 0.0, 0.0
        prev = (torch.roll(a, 1, 0), torch.roll(R, 1, 0), torch.roll(x, 1, 0), first)
        nxt = (torch.roll(a, -1, 0), torch.roll(R, -1, 0), torch.roll(x, -1, 0), last)
        return [prev, nxt]

    # -- solver ---------------------------------------------------------------------------------
    def _solve(self, u, R, x, target, iterations: int, nb_fixed=None):
        smooth = self.w.smooth > 0 and (nb_fixed is not None or u.shape[0] > 1)
        r, J, _ = self._data(u, R, x, target)
        mu = torch.full((u.shape[0],), 1e-3, dtype=u.dtype)
        k = 0
        for k in range(iterations):  # noqa: B007
            if smooth:
                nb = nb_fixed if nb_fixed is not None else self._neighbours(u, R, x)
                rs, Js = self._smooth(u, R, x, nb)
                rr, JJ = torch.cat([r, rs], 1), torch.cat([J, Js], 1)
            else:
                rr, JJ = r, J
            cost = (rr**2).sum(-1)
            Jt = JJ.transpose(1, 2)
            H = Jt @ JJ
            g = (Jt @ rr[..., None])[..., 0]
            # joints on a bound whose descent direction points out of the box leave the system
            lo, hi = self.kin.lower, self.kin.upper
            ga = g[:, : self.na]
            act = ((u <= lo + 1e-12) & (ga > 0)) | ((u >= hi - 1e-12) & (ga < 0))
            if self.n > self.na:
                pose = torch.zeros_like(act[:, :1]).expand(-1, self.n - self.na).clone()
                if self.w.wrist_floor is not None:  # the wrist resting on its floor, pushed down
                    pose[:, -1] = (x[:, 2] <= self.w.wrist_floor + 1e-12) & (g[:, -1] > 0)
                act = torch.cat([act, pose], 1)
            keep = (~act).to(u.dtype)
            H = H * keep[:, :, None] * keep[:, None, :] + torch.diag_embed(act.to(u.dtype))
            g = g * keep
            A = H + torch.diag_embed(mu[:, None] * H.diagonal(dim1=1, dim2=2) + 1e-12)
            L, _ = torch.linalg.cholesky_ex(A)  # A is positive definite: H ⪰ 0 plus the damping
            step = -torch.cholesky_solve(g[..., None], L)[..., 0]
            un = torch.maximum(torch.minimum(u + step[:, : self.na], hi), lo)
            if self.free_wrist:
                Rn = so3_exp(step[:, self.na : self.na + 3]) @ R
                xn = self._floor(x + step[:, self.na + 3 :])
            else:
                Rn, xn = R, x
            rn, Jn, _ = self._data(un, Rn, xn, target)
            cn = (rn**2).sum(-1)
            if smooth:
                cn = cn + self._smooth_cost(un, Rn, xn, nb)
            ok = cn < cost
            u, x = torch.where(ok[:, None], un, u), torch.where(ok[:, None], xn, x)
            R = torch.where(ok[:, None, None], Rn, R)
            r, J = torch.where(ok[:, None], rn, r), torch.where(ok[:, None, None], Jn, J)
            mu = torch.where(ok, mu * 0.3, mu * 10.0).clamp(1e-10, 1e8)
            # converged: no frame's cost still falls by more than ``rtol`` of itself (or 1e-14 m²)
            gain = torch.where(ok, cost - cn, torch.zeros_like(cost))
            if not bool((gain > self.w.rtol * cost + 1e-14).any()):
                break
        self.last_iterations = k + 1
        return u, R, x

    def _initial_position(self, a, R, tips):
        """The wrist position that best fits the fingertips for joints ``a`` and rotation ``R`` (on
        or above the wrist's floor)."""
        return self._floor((tips - self.tips_fn(a) @ R.transpose(-1, -2)).mean(1))

    def _floor(self, x: torch.Tensor) -> torch.Tensor:
        """Wrist positions ``x`` (T, 3) lifted onto the floor where they are below it."""
        if self.w.wrist_floor is None or not self.free_wrist:
            return x
        return torch.cat([x[:, :2], x[:, 2:].clamp(min=self.w.wrist_floor)], dim=1)

    def __call__(self, *args, **kwargs) -> RetargetResult:
        """See :meth:`solve`; runs with one intra-op thread: these tensors are far too small
        to gain from more (and the result does not depend on the machine's thread count)."""
        with limited(1):
            return self.solve(*args, **kwargs)

    def solve(self, tips, wrist_R, joint_targets=None, init_actuated=None, init_wrist_R=None,
              init_wrist_t=None, wrist_t=None, keypoints=None) -> RetargetResult:  # fmt: skip
        """Retarget T frames.

        Args:
            tips: (T, K, 3) target fingertips (world), in the kinematics' fingertip order.
            wrist_R: (T, 3, 3) target wrist rotation (robot convention).
            joint_targets: (T, n_a) targets of the joint-similarity term (default mid-range).
            init_actuated, init_wrist_R, init_wrist_t: warm starts (default: the joint
                targets, the target rotation, the best wrist position for them).
            wrist_t: (T, 3) the human wrist position: held when ``free_wrist`` is off, the
                target of the ``position`` term when it is on (needed when that weight is set).
            keypoints: (T, M, 3) targets of the finger-shape keypoints (``keypoint_frames``
                order); needed when there are any.
        """
        kin, dt = self.kin, self.kin.dtype
        T = tips.shape[0]
        tips, R_t = tips.to(dt), wrist_R.to(dt)
        if self.keypoint_frames:
            if keypoints is None or keypoints.shape[1] != len(self.keypoint_frames):
                raise ValueError(
                    f"the solver has {len(self.keypoint_frames)} finger-shape keypoints; pass their targets"
                )
            tips = torch.cat([tips, keypoints.to(dt)], dim=1)
        mid = ((kin.lower + kin.upper) / 2).expand(T, -1)
        a_t = joint_targets.to(dt).clamp(kin.lower, kin.upper) if joint_targets is not None else mid
        target = {"tips": tips, "R": R_t, "joints": a_t}
        a0 = init_actuated.to(dt) if init_actuated is not None else a_t
        R0 = init_wrist_R.to(dt) if init_wrist_R is not None else R_t
        if not self.free_wrist:
            if wrist_t is None:
                raise ValueError("free_wrist=False needs the wrist position wrist_t")
            x0 = wrist_t.to(dt)
            target["tips_local"] = (tips - x0[:, None]) @ R0
        else:
            if self.w.position > 0:
                if wrist_t is None:
                    raise ValueError("a wrist position weight needs the human wrist position wrist_t")
                target["t"] = wrist_t.to(dt)
            x0 = self._floor(init_wrist_t.to(dt)) if init_wrist_t is not None else self._initial_position(a0, R0, tips)
        u, R, x = self._solve(self._u(a0), R0, x0, target, self.w.iterations)
        iters = self.w.iterations
        for _ in range(self.w.restarts):
            err = self._errors(u, R, x, tips)
            # a local minimum shows as a frame much worse than its trajectory (targets a hand
            # cannot reach exactly leave every frame above an absolute tolerance)
            bar = torch.clamp(self.w.outlier_factor * err.median(), min=self.w.tolerance)
            bad = torch.nonzero(err > bar).flatten()
            if len(bad) == 0:
                break
            sub = {k: v[bad] for k, v in target.items()}
            ub = self._u(mid[bad])
            Rb = R_t[bad]
            xb = self._initial_position(mid[bad], Rb, tips[bad]) if self.free_wrist else x[bad]
            nb = None
            if self.w.smooth > 0 and T > 1:
                full = self._neighbours(u, R, x)
                nb = [tuple(v[bad] for v in n) for n in full]
            ub, Rb, xb = self._solve(ub, Rb, xb, sub, self.w.iterations, nb_fixed=nb)
            better = self._errors(ub, Rb, xb, tips[bad]) < err[bad]
            idx = bad[better]
            u[idx], R[idx], x[idx] = ub[better], Rb[better], xb[better]
            iters += self.w.iterations
        a = u
        p = (self.tips_fn(a) @ R.transpose(-1, -2) + x[:, None])[:, : self.K]
        return RetargetResult(a, kin.full_joints(a), R, x, p, (p - tips[:, : self.K]).norm(dim=-1).mean(-1), iters)

    def _errors(self, u, R, x, tips) -> torch.Tensor:
        """(T,) mean fingertip distance (the keypoints' do not count)."""
        a = u
        p = self.tips_fn(a) @ R.transpose(-1, -2) + x[:, None]
        return (p - tips)[:, : self.K].norm(dim=-1).mean(-1)
