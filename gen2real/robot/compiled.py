"""A compiled fingertip chain: the hand's serial chains as fixed transforms and joint axes read
once from the MuJoCo model, evaluated with plain batched torch ops. Pure functions of the
joints, so ``torch.func`` can vmap their Jacobians (the retargeting solver needs that)."""

from __future__ import annotations

import mujoco
import numpy as np
import roma
import torch


class CompiledTips:
    """Fingertips in the wrist frame as a function of all hand joints.

    Args:
        mjcf: the hand's MJCF; ``root_body`` its wrist body.
        joint_names: order of the joint vector this object takes.
        tips: fingertip site names.
    """

    def __init__(self, mjcf, root_body: str, joint_names, tips, dtype=torch.float64):
        m = mujoco.MjModel.from_xml_path(str(mjcf))
        root = m.body(root_body).id
        self.joint_names = tuple(joint_names)
        self.chains = []  # per tip: [(R_static, p_static, joint index or -1, axis)], site position
        for tip in tips:
            site = m.site(tip)
            bodies = []
            b = int(site.bodyid[0])
            while b != root:
                bodies.append(b)
                b = int(m.body_parentid[b])
            links = []
            for b in reversed(bodies):
                R = roma.unitquat_to_rotmat(torch.tensor(np.roll(m.body_quat[b], -1), dtype=dtype))
                p = torch.tensor(m.body_pos[b], dtype=dtype)
                if m.body_jntnum[b] == 1:
                    j = int(m.body_jntadr[b])
                    if np.any(m.jnt_pos[j] != 0):
                        raise ValueError(f"joint {m.joint(j).name} is off its body origin; not supported")
                    idx = self.joint_names.index(m.joint(j).name)
                    axis = torch.tensor(m.jnt_axis[j], dtype=dtype)
                else:
                    idx, axis = -1, None
                links.append((R, p, idx, axis))
            self.chains.append((links, torch.tensor(m.site_pos[site.id], dtype=dtype)))

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        """(..., n_tips, 3) fingertips in the wrist frame for joints ``q`` (..., n_joints)."""
        out = []
        batch = q.shape[:-1]
        for links, site in self.chains:
            R = torch.eye(3, dtype=q.dtype).expand(*batch, 3, 3)
            p = torch.zeros((*batch, 3), dtype=q.dtype)
            for R_s, p_s, idx, axis in links:
                p = p + (R @ p_s[..., None])[..., 0]
                R = R @ R_s
                if idx >= 0:
                    R = R @ roma.rotvec_to_rotmat(axis * q[..., idx : idx + 1])
            out.append(p + (R @ site[..., None])[..., 0])
        return torch.stack(out, dim=-2)
