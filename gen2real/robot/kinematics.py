"""Batched, differentiable forward kinematics of a robot hand with pytorch-kinematics.

The chain is built from an MJCF file. pytorch-kinematics' MJCF loader looks joint types up
in a dict keyed by ``mujoco.mjtJoint``; on MuJoCo 4 the enum no longer hashes equal to the
plain ints MuJoCo's model views return, so the lookup is given a table that answers both,
for the duration of the build (the installed package is not modified).
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import mujoco
import torch


class _JointTypes(dict):
    def __missing__(self, key):
        return dict.__getitem__(self, mujoco.mjtJoint(int(key)))


@contextlib.contextmanager
def _mujoco4_joint_types():
    import pytorch_kinematics.mjcf as pk_mjcf

    original = pk_mjcf.JOINT_TYPE_MAP
    pk_mjcf.JOINT_TYPE_MAP = _JointTypes(original)
    try:
        yield
    finally:
        pk_mjcf.JOINT_TYPE_MAP = original


def _unit_axes(chain):
    """``chain`` with every joint axis normalized again in the chain's own dtype.

    pytorch-kinematics normalizes a joint axis when it builds the frame, in float32; cast to
    float64 an oblique axis (a thumb's) is then a unit vector only to ~1e-8, and rotations
    about it are off by as much (the compiled fingertip chain, which assumes unit axes, then
    disagrees with the chain's own FK). Axes along x, y or z are exact either way."""

    def walk(frame) -> None:
        j = frame.joint
        if j is not None and j.axis is not None:
            j.axis = j.axis / j.axis.norm()
        for child in frame.children:
            walk(child)

    walk(chain._root)
    chain.axes = chain.axes / chain.axes.norm(dim=-1, keepdim=True)  # the copy its FK reads
    return chain


def chain_from_mjcf(path: str | Path, root_body: str, dtype: torch.dtype = torch.float32):
    """A pytorch-kinematics chain from an MJCF file, rooted at ``root_body``."""
    import pytorch_kinematics as pk

    with _mujoco4_joint_types():
        chain = pk.build_chain_from_mjcf(Path(path).read_text(), body=root_body)
    return _unit_axes(chain.to(dtype=dtype))


def _joint_limits(chain) -> dict[str, tuple[float, float]]:
    """Joint name → (lower, upper), walking the chain's frames."""
    out: dict[str, tuple[float, float]] = {}

    def walk(frame) -> None:
        j = frame.joint
        if j is not None and j.joint_type != "fixed" and j.limits is not None:
            out[j.name] = (float(j.limits[0]), float(j.limits[1]))
        for child in frame.children:
            walk(child)

    walk(chain._root)
    return out


class HandKinematics:
    """Fingertip positions of a hand given its actuated joints and its wrist pose.

    Args:
        mjcf: the hand's MJCF (or URDF) file; ``root_body`` its wrist body (its own joints are
            ignored: the wrist pose is an input; a URDF's root link is its wrist).
        actuated: names of the actuated joints (the optimization variables).
        couplings: actuated joint → [(follower, multiplier, offset)].
        tips: names of the fingertip sites.
    """

    def __init__(self, mjcf, root_body, actuated, couplings, tips, dtype=torch.float64):
        path = Path(mjcf)
        self.chain_mjcf, self.root_body = path, root_body
        if path.suffix.lower() == ".urdf":  # a bring-your-own hand: the chain's root is the URDF's
            import pytorch_kinematics as pk

            self.chain = _unit_axes(pk.build_chain_from_urdf(path.read_bytes()).to(dtype=dtype))
        else:
            self.chain = chain_from_mjcf(path, root_body, dtype)
        self.names = self.chain.get_joint_parameter_names()
        self.actuated, self.tips, self.dtype = tuple(actuated), tuple(tips), dtype
        n = len(self.names)
        # full joints = A @ actuated + b  (couplings are linear)
        A = torch.zeros((n, len(self.actuated)), dtype=dtype)
        b = torch.zeros(n, dtype=dtype)
        for i, name in enumerate(self.actuated):
            A[self.names.index(name), i] = 1.0
            for follower, k, off in couplings.get(name, []):
                A[self.names.index(follower), i] = k
                b[self.names.index(follower)] = off
        self.A, self.b = A, b
        limits = _joint_limits(self.chain)  # by name: the chain's own limit lists follow another order
        self.joint_lower = torch.tensor([limits[j][0] for j in self.names], dtype=dtype)
        self.joint_upper = torch.tensor([limits[j][1] for j in self.names], dtype=dtype)
        # The actuated range in which every coupled follower stays inside its own limits too
        # (the Inspire's thumb followers would pass theirs by 4e-4 rad at full pitch otherwise).
        lower, upper = [], []
        for i, name in enumerate(self.actuated):
            lo, hi = limits[name]
            for f in range(n):
                k = float(A[f, i])
                if f == self.names.index(name) or k == 0.0:
                    continue
                a, c = (self.joint_lower[f] - b[f]) / k, (self.joint_upper[f] - b[f]) / k
                lo, hi = max(lo, float(min(a, c))), min(hi, float(max(a, c)))
            if lo > hi:
                raise ValueError(f"joint {name}: its couplings leave no range inside every follower's limits")
            lower.append(lo)
            upper.append(hi)
        self.lower = torch.tensor(lower, dtype=dtype)
        self.upper = torch.tensor(upper, dtype=dtype)
        self._compiled = None

    @property
    def compiled(self):
        """The :class:`~gen2real.robot.compiled.CompiledTips` of this hand (built once)."""
        if self._compiled is None:
            from gen2real.robot.compiled import CompiledTips

            self._compiled = CompiledTips(self.chain, self.tips, self.A, self.b, self.dtype)
        return self._compiled

    def full_joints(self, actuated: torch.Tensor) -> torch.Tensor:
        """(..., n_joints) all joints from (..., n_actuated), in ``self.names`` order."""
        return actuated @ self.A.T + self.b

    def fingertips(self, actuated: torch.Tensor, R: torch.Tensor | None = None, t: torch.Tensor | None = None):
        """(N, n_tips, 3) fingertips for (N, n_actuated) joints, in the world if the wrist
        rotation ``R`` (N, 3, 3) and position ``t`` (N, 3) are given, else in the wrist frame."""
        fk = self.chain.forward_kinematics(self.full_joints(actuated))
        p = torch.stack([fk[name].get_matrix()[:, :3, 3] for name in self.tips], dim=1)
        if R is not None:
            p = p @ R.transpose(-1, -2) + t[:, None, :]
        return p
