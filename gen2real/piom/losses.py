"""PIOM's training objective, as the paper writes it (section "Loss Function"):

    L_total = λ_rec (λ^O L^O_PC + λ^H L^H_PC + λ_JA L_JA) + λ_smooth L_smooth + λ_pene L_pene

every term masked by the frame mask m_bt (real frames of the target):

* L^O_PC, L^H_PC: mean Euclidean distance of corresponding points, the object's mesh points under
  the predicted vs the true pose and the hand model's skin points under the predicted vs the true
  wrist and joint angles (differentiable skin).
* L_JA: mean squared norm of the joint-angle error.
* L_smooth: over adjacent frame pairs, max(0, -α) + max(0, -γ), α the dot product of consecutive
  relative axis-angle rotations and γ the cosine of consecutive velocities, for the wrist and the
  object. Departures: the sum is divided by the number of terms (so λ_smooth does not depend on the
  batch size), and the cosine's denominator has ``smooth_eps_m`` per frame added to each speed
  (``PIOMLossConfig.smooth_eps_m``), so that a still object's noise is not a reversal.
* L_pene: mean over the hand's skin points of max(0, -δ), δ the point's signed distance to the
  object surface under the predicted poses (the object's signed-distance grid).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import roma
import torch

from gen2real.piom.configuration import PIOMLossConfig
from gen2real.piom.modeling import PoseBatch, hand_points, object_cloud

#: signed distance of object-frame points (..., 3) → (...,), metres, < 0 inside; one per sequence
SDF = Callable[[torch.Tensor], torch.Tensor]


def masked_mean(x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """Mean of ``x`` (B, T, ...) over the frames where ``m`` (B, T) is true (and all trailing axes)."""
    m = m.to(x.dtype)
    while m.dim() < x.dim():
        m = m[..., None]
    m = m.expand_as(x)
    return (x * m).sum() / m.sum().clamp_min(1.0)


def relative_rotvecs(R: torch.Tensor) -> torch.Tensor:
    """(B, T, 3, 3) → (B, T-1, 3) the axis-angle of each step R_t^T R_{t+1}."""
    return roma.rotmat_to_rotvec(R[:, :-1].transpose(-1, -2) @ R[:, 1:])


def smoothness(t: torch.Tensor, R: torch.Tensor, m: torch.Tensor, eps: float) -> torch.Tensor:
    """The paper's reversal penalty of one rigid trajectory: (B, T, 3) positions, (B, T, 3, 3) rotations."""
    if t.shape[1] < 3:
        return t.new_zeros(())
    pair = m[:, 2:] & m[:, 1:-1] & m[:, :-2]
    r = relative_rotvecs(R)
    alpha = (r[:, :-1] * r[:, 1:]).sum(-1)
    v = t[:, 1:] - t[:, :-1]
    speed = v.norm(dim=-1) + eps
    gamma = (v[:, :-1] * v[:, 1:]).sum(-1) / (speed[:, :-1] * speed[:, 1:])
    return masked_mean(torch.relu(-alpha) + torch.relu(-gamma), pair)


def penetration(hand_pts: torch.Tensor, pose: PoseBatch, sdfs: Sequence[SDF], m: torch.Tensor) -> torch.Tensor:
    """Mean depth (m) of the hand's skin points inside the object, over the masked frames."""
    depth = penetration_depths(hand_pts, pose, sdfs)
    return masked_mean(depth, m)


def penetration_depths(hand_pts: torch.Tensor, pose: PoseBatch, sdfs: Sequence[SDF]) -> torch.Tensor:
    """(B, T, V) how deep (m, >= 0) each skin point lies inside its sequence's object."""
    local = torch.einsum("btji,btnj->btni", pose.object_R, hand_pts - pose.object_t[:, :, None])
    out = []
    for b, sdf in enumerate(sdfs):
        s = pose.object_scale[b]
        out.append(torch.relu(-sdf(local[b] / s) * s))
    return torch.stack(out)


def piom_loss(
    pred: PoseBatch,
    true: PoseBatch,
    mask: torch.Tensor,
    object_model: torch.Tensor,
    sdfs: Sequence[SDF],
    hand,
    cfg: PIOMLossConfig,
) -> tuple[torch.Tensor, dict[str, float]]:
    """``(L_total, {term: value})`` of a batch: ``pred`` and ``true`` poses, ``mask`` (B, T) the
    real frames, ``object_model`` (B, M, 3) scale-1 object points, ``sdfs`` one signed distance
    per sequence, ``hand`` the hand model."""
    s = true.object_scale[:, None, None]
    obj_pred = object_cloud(object_model * s, pred)
    obj_true = object_cloud(object_model * s, true)
    l_obj = masked_mean((obj_pred - obj_true).norm(dim=-1), mask)
    hand_pred = hand_points(hand, pred)
    with torch.no_grad():
        hand_true = hand_points(hand, true)
    l_hand = masked_mean((hand_pred - hand_true).norm(dim=-1), mask)
    l_ja = masked_mean(((pred.joints - true.joints) ** 2).sum(-1), mask)
    l_rec = cfg.object_points * l_obj + cfg.hand_points * l_hand + cfg.joint_angles * l_ja
    l_smooth = smoothness(pred.wrist_t, pred.wrist_R, mask, cfg.smooth_eps_m) + smoothness(
        pred.object_t, pred.object_R, mask, cfg.smooth_eps_m
    )
    l_pene = penetration(hand_pred, pred, sdfs, mask) if cfg.penetration > 0 else hand_pred.new_zeros(())
    total = cfg.reconstruction * l_rec + cfg.smooth * l_smooth + cfg.penetration * l_pene
    terms = {
        "total": total,
        "object_points": l_obj,
        "hand_points": l_hand,
        "joint_angles": l_ja,
        "smooth": l_smooth,
        "penetration": l_pene,
    }
    return total, {k: float(v.detach()) for k, v in terms.items()}
