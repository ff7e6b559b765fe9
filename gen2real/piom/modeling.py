"""PIOM, the paper's Physics-aware Interaction Optimization Model, top to bottom.

    parsed trajectory (wrist, joint angles, object pose per frame)
      │  hand cloud = the hand model's skin under the parsed pose; object cloud = mesh points under it
      ├─ smoothed over time (a Gaussian weighted by frame validity: unobserved frames filled from their
      │  neighbours; our addition, see PIOMModelConfig.smooth_frames): the trajectory the heads correct
      ├─ TokenPointNet (one, shared by hand and object): K centres by farthest point sampling,
      │  ball query of each centre's neighbourhood, a PointNet per neighbourhood → K tokens
      ├─ cross-attention: hand tokens attend to object tokens, object tokens to hand tokens
      ├─ pose token: the frame's pose, linearly projected
      ├─ PGCA: self-attention inside each frame over {hand tokens, object tokens, pose token}
      ├─ temporal transformer over the frames (sinusoidal positional encoding), plus a linear view of
      │  each frame's neighbours' poses (a 1-D convolution: our addition, see PIOMModelConfig.local_window)
      └─ heads: per frame a residual of the wrist (translation, 6-D rotation), the 45 joint angles
         and the object (translation, 6-D rotation), applied to the smoothed pose

The object being rigid, its neighbourhoods' PointNet runs once per sequence in the object's frame
(each frame then embeds where the centres are); the hand's runs per frame, on neighbourhoods
fixed once on the rest pose (its skin points correspond from frame to frame: no ball query per frame).

Farthest point sampling is done once per cloud *topology*, not per frame: on the object's surface
samples (a rigid cloud's sampling moves with it, exactly) and on the hand model's skin in its rest
pose (the skin points correspond from frame to frame, so each hand token stays on one patch of
skin as the fingers move, which is also what the temporal transformer wants to compare). Per-frame
sampling cost 1.7 ms a cloud with open3d, 2 s of a 16 × 75-frame batch; this way it costs nothing.

Rotations in and out are 6-D (Zhou et al. 2019, the first two columns of the matrix), never
Euler angles; a residual rotation is composed with the smoothed one, so the zero-initialised heads
start the model as the smoothing alone. Positions are taken relative to the sequence's centre (the mean
object position over the valid frames), so the model does not depend on where the scene is.

Shapes: B sequences of T frames; ``mask`` (B, T) marks real (not padded) frames; ``valid`` (B, T, 2)
the frames whose parsed hand / object was observed (an invalid frame holds the last valid estimate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import roma
import torch
from torch import nn

from gen2real.geometry.sampling import farthest_point_indices
from gen2real.piom.configuration import PIOMModelConfig

#: per-frame pose features: wrist translation (3) and 6-D rotation, 45 joint angles, object translation
#: and 6-D rotation, and the two validity flags (hand, object)
POSE_FEATURES = 3 + 6 + 45 + 3 + 6 + 2
#: m, the unit positions are fed to the network in (a hand-object scene spans tenths of a metre)
POSITION_UNIT_M = 0.1
#: per-frame outputs: residuals of the same, without the flags
POSE_OUTPUTS = POSE_FEATURES - 2


# -- the pose of a batch of trajectories ---------------------------------------------------------
@dataclass(frozen=True)
class PoseBatch:
    """Hand and object poses of B sequences over T frames (torch, float32, one frame of reference).

    ``wrist_R`` / ``object_R`` (B, T, 3, 3), ``wrist_t`` / ``object_t`` (B, T, 3) m, ``joints``
    (B, T, 45) MANO axis-angles (rad), ``hand_scale`` / ``object_scale`` (B,) size factors."""

    wrist_t: torch.Tensor
    wrist_R: torch.Tensor
    joints: torch.Tensor
    object_t: torch.Tensor
    object_R: torch.Tensor
    hand_scale: torch.Tensor
    object_scale: torch.Tensor

    def map(self, fn) -> PoseBatch:
        """Apply ``fn`` to every tensor."""
        return PoseBatch(**{f.name: fn(getattr(self, f.name)) for f in fields(self)})

    def shifted(self, offset: torch.Tensor) -> PoseBatch:
        """Positions moved by ``offset`` (B, 3)."""
        return replace(self, wrist_t=self.wrist_t + offset[:, None], object_t=self.object_t + offset[:, None])


def to_6d(R: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) → (..., 6): the first two columns."""
    return R[..., :, :2].transpose(-1, -2).reshape(*R.shape[:-2], 6)


def from_6d(x: torch.Tensor) -> torch.Tensor:
    """(..., 6) → (..., 3, 3) by Gram-Schmidt (roma)."""
    return roma.special_gramschmidt(x.reshape(*x.shape[:-1], 2, 3).transpose(-1, -2))


_IDENTITY_6D = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)


# -- the clouds ---------------------------------------------------------------------------------
def ball_query_indices(points: torch.Tensor, centres: torch.Tensor, radius: float, n: int) -> torch.Tensor:
    """(N, P, 3), (N, K, 3) → (N, K, n) indices of each centre's ``n`` nearest points, those beyond
    ``radius`` replaced by the nearest one (a ball query padded the usual way)."""
    d = torch.cdist(centres, points)  # (N, K, P)
    n = min(n, points.shape[1])
    dist, idx = d.topk(n, dim=-1, largest=False)
    return torch.where(dist <= radius, idx, idx[..., :1])


def ball_query(points: torch.Tensor, centres: torch.Tensor, radius: float, n: int) -> torch.Tensor:
    """(N, P, 3), (N, K, 3) → (N, K, n, 3): :func:`ball_query_indices`' points, relative to their centre."""
    idx = ball_query_indices(points, centres, radius, n)
    group = torch.gather(points[:, None].expand(-1, centres.shape[1], -1, -1), 2, idx[..., None].expand(-1, -1, -1, 3))
    return group - centres[:, :, None]


class TokenPointNet(nn.Module):
    """A cloud → K tokens: farthest-point centres, ball-query neighbourhoods, a PointNet each
    (shared point MLP, max pool) plus an embedding of the centre's position."""

    def __init__(self, dim: int, radius: float, neighbours: int):
        super().__init__()
        self.radius, self.neighbours = radius, neighbours
        self.point_mlp = nn.Sequential(nn.Linear(3, dim // 2), nn.GELU(), nn.Linear(dim // 2, dim))
        self.centre_mlp = nn.Sequential(nn.Linear(3, dim), nn.GELU(), nn.Linear(dim, dim))

    def local(self, points: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
        """(N, P, 3), (N, K, 3) → (N, K, d): the PointNet of each centre's neighbourhood."""
        return self.grouped(ball_query(points, centres, self.radius, self.neighbours))

    def grouped(self, group: torch.Tensor, centres: torch.Tensor | None = None) -> torch.Tensor:
        """(N, K, n, 3) neighbourhoods relative to their centres → (N, K, d) their PointNet (plus the
        embedding of the ``centres`` when given)."""
        out = self.point_mlp(group / self.radius).amax(dim=2)
        return out if centres is None else out + self.centre_mlp(centres / POSITION_UNIT_M)

    def forward(self, points: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
        """``points`` (N, P, 3) and their farthest-point ``centres`` (N, K, 3) → tokens (N, K, d)."""
        return self.grouped(ball_query(points, centres, self.radius, self.neighbours), centres)


class CrossAttention(nn.Module):
    """``a`` attends to ``b`` (pre-norm, residual)."""

    def __init__(self, dim: int, heads: int, dropout: float):
        super().__init__()
        self.norm_a, self.norm_b = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.attn = nn.MultiheadAttention(dim, heads, dropout=dropout, batch_first=True)

    def forward(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        kv = self.norm_b(b)
        return a + self.attn(self.norm_a(a), kv, kv, need_weights=False)[0]


def _encoder(cfg: PIOMModelConfig, layers: int) -> nn.TransformerEncoder:
    layer = nn.TransformerEncoderLayer(
        cfg.dim, cfg.heads, cfg.feedforward, cfg.dropout, activation="gelu", batch_first=True, norm_first=True
    )
    return nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)


def sinusoidal_encoding(T: int, dim: int, dtype=torch.float32) -> torch.Tensor:
    """(T, dim) positional encoding of Vaswani et al. (2017)."""
    pos = torch.arange(T, dtype=torch.float64)[:, None]
    freq = torch.exp(torch.arange(0, dim, 2, dtype=torch.float64) * (-math.log(10000.0) / dim))
    pe = torch.zeros(T, dim, dtype=torch.float64)
    pe[:, 0::2] = torch.sin(pos * freq)
    pe[:, 1::2] = torch.cos(pos * freq[: dim // 2])
    return pe.to(dtype)


# -- the model ----------------------------------------------------------------------------------
class PIOM(nn.Module):
    """The model. ``hand`` is a :class:`~gen2real.hand.HandModel` with ``cfg.hand_points`` skin
    points (it poses the hand cloud); object clouds come with each batch (:meth:`forward`)."""

    def __init__(self, cfg: PIOMModelConfig, hand=None):
        super().__init__()
        from gen2real.hand import HandModel

        self.cfg = cfg
        self.hand = hand if hand is not None else HandModel(n_points=cfg.hand_points)
        zeros = self.hand.zeros(())
        rest = self.hand(*zeros).points.detach().numpy()
        idx = farthest_point_indices(rest, cfg.hand_keypoints)
        self.register_buffer("hand_centres", torch.as_tensor(idx, dtype=torch.long), persistent=False)
        # the skin's points correspond from frame to frame: each centre's ball query is done once, on the
        # rest pose (a patch of skin stays that patch as the fingers move), then only gathered per frame
        rest_t = torch.as_tensor(rest)[None]
        groups = ball_query_indices(rest_t, rest_t[:, idx], cfg.radius_m, cfg.neighbours)[0]
        self.register_buffer("hand_groups", groups, persistent=False)
        d = cfg.dim
        self.tokens = TokenPointNet(d, cfg.radius_m, cfg.neighbours)  # shared by hand and object
        self.type_embedding = nn.Parameter(torch.zeros(3, d))  # hand, object, pose
        if cfg.cross_attention:
            self.hand_to_object = CrossAttention(d, cfg.heads, cfg.dropout)
            self.object_to_hand = CrossAttention(d, cfg.heads, cfg.dropout)
        self.pose_token = nn.Linear(POSE_FEATURES, d)
        self.pgca = _encoder(cfg, cfg.pgca_layers) if cfg.pgca and cfg.pgca_layers > 0 else None
        self.frame = nn.Sequential(nn.LayerNorm(3 * d), nn.Linear(3 * d, d))
        self.temporal = _encoder(cfg, cfg.temporal_layers)
        # the frame's neighbours' poses, linearly: the heads' direct view of the local motion
        # (our addition; see PIOMModelConfig.local_window)
        self.local_motion = nn.Conv1d(POSE_FEATURES, d, kernel_size=cfg.local_window, padding=cfg.local_window // 2)
        self.head = nn.Sequential(nn.LayerNorm(d), nn.Linear(d, POSE_OUTPUTS))
        nn.init.zeros_(self.head[1].weight)  # start as the identity: the parsed trajectory itself
        nn.init.zeros_(self.head[1].bias)
        nn.init.normal_(self.type_embedding, std=0.02)

    # clouds of the (centred) input poses
    def hand_cloud(self, pose: PoseBatch) -> torch.Tensor:
        """(B, T, V, 3) the hand model's skin under ``pose``."""
        return hand_points(self.hand, pose)

    def forward(
        self,
        pose: PoseBatch,
        valid: torch.Tensor,
        mask: torch.Tensor,
        object_model: torch.Tensor,
        object_centres: torch.Tensor,
    ) -> PoseBatch:
        """Refine ``pose`` (the parsed trajectories).

        Args:
            pose: the parsed poses.
            valid: (B, T, 2) bool, frames whose parsed hand / object was observed.
            mask: (B, T) bool, real frames (False: padding).
            object_model: (B, M, 3) each sequence's object surface points in its object frame,
                at scale 1.
            object_centres: (B, K^O, 3) their farthest point sampling
                (:func:`farthest_point_indices`, once per object).

        Returns:
            the refined poses, in the frame of ``pose``.
        """
        B, T = mask.shape
        w = (valid[..., 1] & mask).to(pose.object_t.dtype)
        count = w.sum(1, keepdim=True)
        w = torch.where(count > 0, w, mask.to(w.dtype))  # no valid frame: centre on all of them
        centre = (pose.object_t * w[..., None]).sum(1) / w.sum(1, keepdim=True).clamp_min(1.0)
        raw = pose.shifted(-centre)
        local = smooth_poses(raw, valid & mask[..., None], self.cfg.smooth_frames)

        feats = pose_features(local, valid, POSITION_UNIT_M)  # (B, T, F)
        hand_pts = self.hand_cloud(local).reshape(B * T, -1, 3)
        hand_centres = hand_pts[:, self.hand_centres]
        s = local.object_scale[:, None, None]
        h = self.tokens.grouped(hand_pts[:, self.hand_groups] - hand_centres[:, :, None], hand_centres)
        h = h + self.type_embedding[0]
        # a rigid object's neighbourhoods do not change in its own frame: their PointNet runs once per
        # sequence there, and each frame adds the embedding of where its centres are
        o_local = self.tokens.local(object_model * s, object_centres * s)  # (B, K, d)
        obj_centres = object_cloud(object_centres * s, local)  # (B, T, K, 3)
        o = o_local[:, None] + self.tokens.centre_mlp(obj_centres / POSITION_UNIT_M)
        o = o.reshape(B * T, -1, o.shape[-1]) + self.type_embedding[1]
        if self.cfg.cross_attention:
            h, o = self.hand_to_object(h, o), self.object_to_hand(o, h)
        p = self.pose_token(feats.reshape(B * T, 1, -1)) + self.type_embedding[2]
        z = torch.cat([h, o, p], dim=1)  # Z_t = {h_t, o_t, τ_t}
        if self.pgca is not None:
            z = self.pgca(z)
        kh = h.shape[1]
        frame = torch.cat([z[:, -1], z[:, :kh].amax(1), z[:, kh:-1].amax(1)], dim=-1)
        x = self.frame(frame).reshape(B, T, -1) + sinusoidal_encoding(T, self.cfg.dim, frame.dtype)
        x = self.temporal(x, src_key_padding_mask=~mask)
        raw_feats = pose_features(raw, valid, POSITION_UNIT_M)  # what smoothing removed is in view too
        x = x + self.local_motion(raw_feats.transpose(1, 2)).transpose(1, 2)
        return apply_residual(local, self.head(x), self.cfg).shifted(centre)


def gaussian_smooth(x: torch.Tensor, w: torch.Tensor, sigma: float) -> torch.Tensor:
    """(B, T, C) signals smoothed over T: at each frame, the value at that frame of a straight line
    fitted to the frames around it, each weighted by a Gaussian of ``sigma`` frames and by ``w``
    (B, T) (0: unobserved, filled from its neighbours). A line, not a mean, so that a steady
    motion is kept at the clip's ends and across a gap; where the weighted frames do not spread
    enough to fit a line (one side of a frame, one frame) the weighted mean; a frame with no weight
    within three sigmas keeps its own value."""
    r = max(1, math.ceil(3.0 * sigma))
    u = torch.arange(-r, r + 1, dtype=x.dtype)
    g = torch.exp(-0.5 * (u / sigma) ** 2)
    B, T, C = x.shape
    w = w.to(x.dtype)[:, None]  # (B, 1, T)
    kernels = torch.stack([g, g * u, g * u * u])[:, None]  # (3, 1, 2r+1): moments 0, 1, 2
    s0, s1, s2 = nn.functional.conv1d(w, kernels, padding=r).unbind(1)  # (B, T) each
    wx = (x * w[:, 0, :, None]).transpose(1, 2).reshape(B * C, 1, T)
    t0, t1 = nn.functional.conv1d(wx, kernels[:2], padding=r).reshape(B, C, 2, T).unbind(2)  # (B, C, T)
    s0, s1, s2 = s0[:, None], s1[:, None], s2[:, None]
    det = s0 * s2 - s1 * s1
    line = (s2 * t0 - s1 * t1) / det.clamp_min(1e-9)
    mean = t0 / s0.clamp_min(1e-9)
    out = torch.where(det > 0.05 * s0 * s2, line, mean)
    return torch.where(s0 > 1e-3, out, x.transpose(1, 2)).transpose(1, 2)


def smooth_poses(pose: PoseBatch, valid: torch.Tensor, sigma: float) -> PoseBatch:
    """The validity-weighted Gaussian smoothing of a batch's poses (:func:`gaussian_smooth`;
    ``valid`` (B, T, 2): hand, object): positions and joint angles directly, rotations through
    their 6-D form and back to the nearest rotation (Gram-Schmidt). ``sigma`` 0: ``pose`` itself."""
    if sigma <= 0:
        return pose
    hw, ow = valid[..., 0], valid[..., 1]
    hand = gaussian_smooth(torch.cat([pose.wrist_t, to_6d(pose.wrist_R), pose.joints], -1), hw, sigma)
    obj = gaussian_smooth(torch.cat([pose.object_t, to_6d(pose.object_R)], -1), ow, sigma)
    return replace(
        pose,
        wrist_t=hand[..., :3],
        wrist_R=from_6d(hand[..., 3:9]),
        joints=hand[..., 9:],
        object_t=obj[..., :3],
        object_R=from_6d(obj[..., 3:]),
    )


def pose_features(pose: PoseBatch, valid: torch.Tensor, unit: float = 0.1) -> torch.Tensor:
    """(B, T, POSE_FEATURES) the pose token's input; positions in units of ``unit`` metres (inputs of
    order one: a hand-object scene spans tenths of a metre)."""
    return torch.cat(
        [
            pose.wrist_t / unit,
            to_6d(pose.wrist_R),
            pose.joints,
            pose.object_t / unit,
            to_6d(pose.object_R),
            valid.to(pose.wrist_t.dtype),
        ],
        dim=-1,
    )


def apply_residual(pose: PoseBatch, out: torch.Tensor, cfg: PIOMModelConfig) -> PoseBatch:
    """The heads' output (B, T, POSE_OUTPUTS) applied to ``pose``: translations added (scaled by
    ``translation_step_m``), rotations composed on the left (6-D residual about the identity; the
    wrist's on the right with ``wrist_rotation_frame`` local),
    joint angles added (scaled by ``joint_step_rad``)."""
    eye = out.new_tensor(_IDENTITY_6D)
    dt_w, dr_w, dj, dt_o, dr_o = out.split([3, 6, 45, 3, 6], dim=-1)
    return replace(
        pose,
        wrist_t=pose.wrist_t + cfg.translation_step_m * dt_w,
        wrist_R=(pose.wrist_R @ from_6d(eye + dr_w))
        if cfg.wrist_rotation_frame == "local"
        else (from_6d(eye + dr_w) @ pose.wrist_R),
        joints=pose.joints + cfg.joint_step_rad * dj,
        object_t=pose.object_t + cfg.translation_step_m * dt_o,
        object_R=from_6d(eye + dr_o) @ pose.object_R,
    )


def hand_points(hand, pose: PoseBatch, keypoints: bool = False) -> torch.Tensor:
    """(B, T, V, 3) the skin points (or (B, T, 21, 3) the keypoints) of the hand model under
    ``pose``: posed at the origin, then rotated by the wrist and moved (what the model's forward
    kinematics does with a wrist rotation, without a round trip through axis-angles)."""
    from gen2real.hand import HandShape

    B, T = pose.joints.shape[:2]
    zeros = pose.joints.new_zeros((B, T, 3))
    scale = pose.hand_scale[:, None].expand(B, T)
    shape = HandShape(scale, torch.ones((B, T, 5), dtype=scale.dtype))
    out = hand(zeros, pose.joints, zeros, shape=shape, with_points=not keypoints)
    pts = out.keypoints if keypoints else out.points
    return torch.einsum("btij,btnj->btni", pose.wrist_R, pts) + pose.wrist_t[:, :, None]


def object_cloud(model: torch.Tensor, pose: PoseBatch) -> torch.Tensor:
    """(B, M, 3) object-frame points (already scaled) → (B, T, M, 3) under ``pose``."""
    return torch.einsum("btij,bmj->btmi", pose.object_R, model) + pose.object_t[:, :, None]


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
