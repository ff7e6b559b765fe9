"""A compiled fingertip chain: fast batched forward kinematics and geometric Jacobians of a
hand's fingertips, for the retargeting solver's inner loop.

The chain is read from pytorch-kinematics (so any URDF or MJCF hand works): every frame is
``T_parent @ S @ Rot(axis, q)`` with ``S`` the static transform from the parent frame. ``S``
is measured from pytorch-kinematics' own forward kinematics at ``q = 0`` and the model is
checked against it at random joints when it is built, so the two can never disagree
silently. Each fingertip's path is one padded row of a ``(K, L)`` table (fixed frames merged
into the next joint's static transform), which makes FK one loop over ``L`` links, batched
over frames and fingertips together: about 40 small torch ops however many tips. The
Jacobian is the geometric one, ``∂p/∂q_j = w_j × (p - o_j)``, mapped to the actuated joints
through the linear couplings. pytorch-kinematics' general FK over every frame costs several
times more per call, which the solver pays once per iteration (see ``gen2real bench``).
"""

from __future__ import annotations

import torch

_LEVI_CIVITA = torch.zeros(3, 3, 3, dtype=torch.float64)
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _LEVI_CIVITA[_i, _j, _k], _LEVI_CIVITA[_j, _i, _k] = 1.0, -1.0


def _skew(v: torch.Tensor) -> torch.Tensor:
    """``[v]×`` (..., 3, 3) with ``[v]× w = v × w``: ``-ε_ijk v_k`` as one product and sum."""
    return -(_LEVI_CIVITA.to(v.dtype) * v[..., None, None, :]).sum(-1)


def _mm(A: torch.Tensor, B: torch.Tensor) -> torch.Tensor:
    """3x3 products in structure-of-arrays layout ``(3, 3, ...)``: one multiply and one sum
    over a leading axis, several times cheaper than ``bmm`` on thousands of 3x3 blocks."""
    return (A[:, :, None] * B[None]).sum(1)


def _mv(A: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """``(3, 3, ...) @ (3, ...)`` in structure-of-arrays layout."""
    return (A * v[None]).sum(1)


class CompiledTips:
    """Fingertips of a hand, in its root (wrist) frame, as a function of the actuated joints.

    Args:
        chain: a pytorch-kinematics chain rooted at the wrist.
        tips: fingertip frame names (sites of an MJCF, links of a URDF).
        A, b: the linear couplings: all joints (chain order) = ``A @ actuated + b``.
    """

    def __init__(self, chain, tips, A: torch.Tensor, b: torch.Tensor, dtype=torch.float64):
        self.dtype = dtype
        self.names = chain.get_joint_parameter_names()
        n = len(self.names)
        self.A, self.b = A.to(dtype), b.to(dtype)
        parents: dict[str, tuple[str | None, str | None, torch.Tensor | None]] = {}

        def walk(frame, parent):
            j = frame.joint
            moving = j is not None and j.joint_type != "fixed"
            if moving and j.joint_type != "revolute":
                raise ValueError(f"joint {j.name}: only revolute joints are supported, not {j.joint_type}")
            parents[frame.name] = (parent, j.name if moving else None, j.axis.to(dtype) if moving else None)
            for c in frame.children:
                walk(c, frame.name)

        walk(chain._root, None)
        zero = chain.forward_kinematics(torch.zeros(1, n, dtype=dtype))
        T0 = {k: v.get_matrix()[0].to(dtype) for k, v in zero.items()}
        rows = []
        for tip in tips:
            if tip not in parents:
                raise ValueError(f"fingertip frame {tip!r} is not in the chain")
            path = []
            f = tip
            while parents[f][0] is not None:
                path.append(f)
                f = parents[f][0]
            links = []  # (S (4x4) from the previous joint frame, joint index, axis)
            prev = f  # the root
            for name in reversed(path):
                _, jname, axis = parents[name]
                if jname is None:
                    continue
                S = torch.linalg.inv(T0[prev]) @ T0[name]
                links.append((S, self.names.index(jname), axis))
                prev = name
            site = torch.linalg.inv(T0[prev]) @ T0[tip]
            rows.append((links, site[:3, 3]))
        K, L = len(rows), max(1, max(len(r[0]) for r in rows))
        eye = torch.eye(3, dtype=dtype)
        R_s = eye.repeat(K, L, 1, 1)
        p_s = torch.zeros(K, L, 3, dtype=dtype)
        axes = torch.zeros(K, L, 3, dtype=dtype)
        axes[..., 2] = 1.0
        idx = torch.full((K, L), n, dtype=torch.long)  # n: an always-zero padding joint
        site = torch.zeros(K, 3, dtype=dtype)
        for k, (links, s) in enumerate(rows):
            for i, (S, j, axis) in enumerate(links):
                R_s[k, i], p_s[k, i], axes[k, i], idx[k, i] = S[:3, :3], S[:3, 3], axis, j
            site[k] = s
        Kx = _skew(axes)

        def soa(x):  # (K, L, 3[, 3]) -> (L, 3[, 3], 1, K): links first, then rows, batch, tips
            return x.permute(1, *range(2, x.ndim), 0)[..., None, :].contiguous()

        # Rot(axis, q) = I + sin q K + (1 - cos q) K², so S Rot = S + sin q SK + (1 - cos q) SK²
        self._R_s, self._RK, self._RK2 = soa(R_s), soa(R_s @ Kx), soa(R_s @ Kx @ Kx)  # (L, 3, 3, 1, K)
        self._p_s, self._axes = soa(p_s), soa(axes)  # (L, 3, 1, K)
        self._site = site.T[:, None, :].contiguous()  # (3, 1, K)
        self._idx = idx
        A_ext = torch.cat([self.A, torch.zeros(1, self.A.shape[1], dtype=dtype)])
        self._G = A_ext[idx]  # (K, L, n_actuated): d(link angle)/d(actuated)
        self._b_lin = torch.cat([self.b, torch.zeros(1, dtype=dtype)])[idx]  # (K, L)
        self._check(chain, tips)

    @property
    def n_tips(self) -> int:
        return self._site.shape[-1]

    def _angles(self, actuated: torch.Tensor) -> torch.Tensor:
        return (self._G * actuated[..., None, None, :]).sum(-1) + self._b_lin

    def chain_lengths(self) -> torch.Tensor:
        """(K,) length of each fingertip's chain at zero joints: wrist → each joint → tip."""
        zero = torch.zeros(1, self.A.shape[1], dtype=self.dtype)
        pts = self(zero, points=True)[0]  # (K, L + 2, 3); padding repeats a point (adds 0)
        return (pts[:, 1:] - pts[:, :-1]).norm(dim=-1).sum(-1)

    def __call__(self, actuated: torch.Tensor, jacobian: bool = False, points: bool = False):
        """Fingertips ``(B, K, 3)`` in the wrist frame for actuated joints ``(B, n_a)``; with
        ``jacobian``, also ``∂tips/∂actuated`` ``(B, K, 3, n_a)``."""
        q = self._angles(actuated).permute(2, 0, 1)[:, None, None]  # (L, 1, 1, B, K)
        s, c1 = torch.sin(q), 1.0 - torch.cos(q)
        M = self._R_s + s * self._RK + c1 * self._RK2  # (L, 3, 3, B, K): link transforms, all at once
        L, B, K = q.shape[0], q.shape[3], q.shape[4]
        R = torch.eye(3, dtype=q.dtype)[:, :, None, None].expand(3, 3, B, K)
        p = torch.zeros(3, B, K, dtype=q.dtype)
        origins, axes = [], []
        for i in range(L):
            p = p + _mv(R, self._p_s[i])
            R = _mm(R, M[i])
            origins.append(p)
            axes.append(_mv(R, self._axes[i]))
        tip = p + _mv(R, self._site)  # (3, B, K)
        out = tip.permute(1, 2, 0)
        if points:  # (B, K, L + 2, 3): the wrist, every joint origin, the tip
            pts = torch.stack([torch.zeros_like(tip), *origins, tip], -1)
            return pts.permute(1, 2, 3, 0)
        if not jacobian:
            return out
        o, w = torch.stack(origins, -1), torch.stack(axes, -1)  # (3, B, K, L)
        J = torch.linalg.cross(w, tip[..., None] - o, dim=0)  # (3, B, K, L): ∂tip/∂(link angle)
        Ja = (J[..., None] * self._G).sum(-2)  # (3, B, K, n_a)
        return out, Ja.permute(1, 2, 0, 3)

    def _check(self, chain, tips, n: int = 8) -> None:
        g = torch.Generator().manual_seed(0)
        a = torch.rand(n, self.A.shape[1], generator=g, dtype=self.dtype) * 2.0 - 0.5
        fk = chain.forward_kinematics(a @ self.A.T + self.b)
        ref = torch.stack([fk[t].get_matrix()[:, :3, 3] for t in tips], dim=1).to(self.dtype)
        err = (self(a) - ref).abs().max()
        if err > 1e-9:
            raise ValueError(f"compiled fingertip chain disagrees with pytorch-kinematics by {float(err):.2e} m")
