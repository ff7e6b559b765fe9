"""Hand parsing, default backend: fit the project's hand model to each frame's hand cloud.

Per frame the parameters are the wrist rotation (axis-angle) and position and the 15 joints'
anatomical angles (twist, flexion, abduction; :class:`~gen2real.hand.JointLimits`), i.e. the
45-D MANO pose; the hand's global ``scale`` is fitted on the first frame and then held fixed
over the sequence. Adam minimises, in torch:

* **chamfer**: observed hand points (camera frame) to the nearest skin point, plus the skin
  points facing the camera to the nearest observed point (robust: clipped at ``clip_m``, since
  the object hides part of the hand);
* **silhouette**: every skin point must project inside the hand mask, or onto an occluder (the
  object) or past the image border: a bilinear lookup of the mask's distance transform;
* **joint limits**: squared excursions outside the anatomical boxes;
* **temporal prior**: squared change of the joint angles and the wrist from the previous frame.

The first frame with a visible hand, and any frame whose tracked fit is poor, starts from
``init_candidates`` wrist orientations (the 24 rotations of the cube's symmetry group, twice,
the second set turned 45°) batched in one optimisation; the best few are refined. With
``reinit_every`` set, every that many tracked frames the initialisation runs again and replaces
the tracked fit where its loss without the temporal prior is lower: a hand entering the view,
or seen edge-on, can start in a wrong basin that tracking alone would keep (the backward pass
then carries the better fit to the frames before). With ``flip_every`` set (the default), every
that many tracked frames the tracked hand is also turned 180° about each of its wrist frame's
axes and refitted: from depth alone a hand can be fitted back to front (its palm where its back
is, or its fingers where its wrist is) and still explain the first frames about as well, and
tracking keeps that basin; a turned fit that explains the frame clearly better (``flip_margin``)
replaces it, and the backward pass carries it to the frames before: it takes the backward fit where
that explains a frame better, or where the forward fit turns to its successor's faster than a wrist
can (``max_wrist_turn_deg_s``; the frames before a flip may fit the wrong basin a little better). A frame is
*valid* when it has ``min_pixels`` hand pixels and its mean observed-to-skin distance is under
``max_residual_m``; confidence is ``exp(-residual / residual_scale_m)`` (0 when invalid).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import roma
import torch
from scipy import ndimage
from scipy.spatial.transform import Rotation

from gen2real.config.schema import HandParseConfig
from gen2real.geometry.camera import backproject
from gen2real.hand import HandModel, HandShape, JointLimits
from gen2real.trajectory import HandTrajectory


def turn_degrees(orient_a: torch.Tensor, orient_b: torch.Tensor) -> float:
    """Degrees between two wrist rotations (axis-angle)."""
    rel = Rotation.from_rotvec(orient_a.detach().double().numpy()).inv() * Rotation.from_rotvec(
        orient_b.detach().double().numpy()
    )
    return float(np.degrees(rel.magnitude()))


def prefer_backward(back_loss: float, forward_loss: float, forward_turn_deg: float, max_turn_deg: float) -> bool:
    """The backward pass's choice for one frame: the backward fit (tracked from the successor) where it
    explains the frame better, or where the forward fit turns more than ``max_turn_deg`` to the
    successor's fit, faster than a wrist can (the forward one is then the wrong basin)."""
    return back_loss < forward_loss or forward_turn_deg > max_turn_deg


@dataclass(frozen=True, eq=False)
class HandFit:
    """The fitted hand and how each frame was fitted.

    Args:
        trajectory: the hand, camera frame (its keypoints the fitted motion's own).
        residual: (T,) m, each frame's mean observed-to-skin distance (inf where nothing was fitted).
        clouds: per frame, the observed hand points (N_i, 3), camera frame.
        method: per frame, how it started: ``init``, ``track``, ``reinit``, ``flip``, ``back`` or ``no_hand``.
        seconds: wall time of the fit.
    """

    trajectory: HandTrajectory
    residual: np.ndarray
    clouds: list[np.ndarray]
    method: list[str]
    seconds: float = 0.0


class _Frame:
    """One frame's observations as tensors (and the object's posed surface, where known)."""

    def __init__(self, obs: np.ndarray, hand: np.ndarray, allowed: np.ndarray, K: np.ndarray, dtype,
                 surface: tuple[np.ndarray, np.ndarray] | None = None):  # fmt: skip
        self.obs = torch.as_tensor(obs, dtype=dtype)
        self.surface = None if surface is None else tuple(torch.as_tensor(x, dtype=dtype) for x in surface)
        dist = ndimage.distance_transform_edt(~allowed).astype(np.float32)  # px to the allowed region
        self.dist = torch.as_tensor(dist, dtype=dtype)[None, None]
        self.K = torch.as_tensor(K, dtype=dtype)
        self.h, self.w = hand.shape


def hand_cloud(depth, K, hand_mask, n_max, rng, band_m: float = 0.12) -> np.ndarray:
    """The hand's points: the mask eroded once (edge pixels blend hand and background depth),
    within ``band_m`` of the median depth, statistical outliers removed, at most ``n_max``."""
    inner = ndimage.binary_erosion(hand_mask, iterations=1)
    pts = backproject(depth, K, inner if inner.sum() >= 0.3 * hand_mask.sum() else hand_mask)
    if len(pts) == 0:
        return pts
    pts = pts[np.abs(pts[:, 2] - np.median(pts[:, 2])) < band_m]
    if len(pts) > 20:
        from gen2real.open3d_serial import o3d

        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        _, keep = pcd.remove_statistical_outlier(nb_neighbors=12, std_ratio=2.0)
        pts = pts[np.asarray(keep, dtype=int)]
    if len(pts) > n_max:
        pts = pts[rng.choice(len(pts), n_max, replace=False)]
    return pts


class HandFitter:
    """Fits the hand model to a segmented RGB-D video (see the module docstring)."""

    def __init__(self, K: np.ndarray, config: HandParseConfig, seed: int = 0, dtype=torch.float32):
        self.s = config
        self.seed = seed
        settings = config
        self.K = np.asarray(K, dtype=np.float64)
        self.dtype = dtype
        self.model = HandModel(n_points=settings.points, dtype=dtype)
        self.limits = JointLimits(dtype=dtype)
        # the skin point's outward direction in its capsule frame: a visibility test
        self._rest_local = self.limits.to_local(self.limits.flexion_pose(settings.init_flexion))

    # -- the loss ----------------------------------------------------------------------------
    def _posed(self, orient, transl, local, scale):
        pose = self.limits.from_local(local)
        shape = HandShape(scale, torch.ones((*scale.shape, 5), dtype=self.dtype))
        return self.model(orient, pose, transl, shape=shape), pose

    def _loss(self, fr: _Frame, orient, transl, local, scale, prev=None):
        """(B,) loss and (B,) mean observed-to-skin distance."""
        out, _ = self._posed(orient, transl, local, scale)
        P = out.points  # (B, N, 3)
        shape = HandShape(scale, torch.ones((*scale.shape, 5), dtype=self.dtype))
        A, Bc = self.model.capsule_segments(out, shape)  # (B, C, 3)
        radius = self.model.capsule_radii * scale[:, None]  # (B, C)
        x = fr.obs[None, :, None]  # (1, M, 1, 3)
        ab = (Bc - A)[:, None]  # (B, 1, C, 3)
        t = (((x - A[:, None]) * ab).sum(-1) / (ab * ab).sum(-1).clamp_min(1e-12)).clamp(0, 1)
        seg = torch.linalg.norm(x - (A[:, None] + t[..., None] * ab), dim=-1)  # (B, M, C)
        fwd = (seg - radius[:, None]).min(dim=2).values.abs()  # observed point → capsule skin
        residual = fwd.mean(1)
        d = torch.cdist(fr.obs[None].expand(len(P), -1, -1), P)  # (B, M, N) for the reverse term
        c = self.s.clip_m
        fwd_l = torch.clamp(fwd, max=c).pow(2).mean(1)
        # project the skin: silhouette, and which skin points are inside the image
        z = P[..., 2].clamp_min(1e-3)
        u = fr.K[0, 0] * P[..., 0] / z + fr.K[0, 2]
        v = fr.K[1, 1] * P[..., 1] / z + fr.K[1, 2]
        grid = torch.stack([2 * u / (fr.w - 1) - 1, 2 * v / (fr.h - 1) - 1], -1)[:, None]  # (B, 1, N, 2)
        inside = (grid.abs() <= 1).all(-1)[:, 0].to(self.dtype)
        px = torch.nn.functional.grid_sample(fr.dist.expand(len(P), -1, -1, -1), grid, align_corners=True)[:, 0, 0]
        sil = ((px * z / fr.K[0, 0]).pow(2) * inside).mean(1)
        # reverse chamfer over the skin points that could be seen: facing the camera (a skin
        # point's normal ~ away from its bone) and inside the image (a hand entering the view)
        facing = (self.model.skin_normals(out) * P).sum(-1) < 0
        seen = (facing & (inside > 0)).to(self.dtype).detach()
        rev = torch.clamp(d.min(dim=1).values, max=c).pow(2)
        rev_l = (rev * seen).sum(1) / seen.sum(1).clamp_min(1.0)
        lim = (self.limits.violation(self.limits.from_local(local)) ** 2).sum((-1, -2))
        s = self.s
        loss = (
            s.chamfer_weight * fwd_l
            + s.reverse_weight * rev_l
            + s.silhouette_weight * sil
            + s.limit_weight * 1e-3 * lim
        )
        if fr.surface is not None and s.penetration_weight > 0:
            # no skin inside the object: depth under the nearest surface sample, along its outward normal
            q, nrm = fr.surface
            near = torch.cdist(P, q[None].expand(len(P), -1, -1)).argmin(-1)  # (B, N)
            depth_in = -((P - q[near]) * nrm[near]).sum(-1)
            loss = loss + s.penetration_weight * torch.clamp(depth_in, min=0.0, max=c).pow(2).mean(1)
        if prev is not None:
            p_orient, p_transl, p_local = prev
            rot = roma.rotvec_to_rotmat(orient) - roma.rotvec_to_rotmat(p_orient)[None]
            loss = loss + 1e-3 * (s.temporal_weight * (local - p_local[None]).pow(2).sum((-1, -2))
                                  + s.wrist_temporal_weight * (100 * (transl - p_transl[None]).pow(2).sum(-1)
                                                               + 0.1 * rot.pow(2).sum((-1, -2))))  # fmt: skip
        return loss, residual

    def _optimize(self, fr, orient, transl, local, scale, iters, prev=None, fit_scale=False):
        params = [orient, transl, local] + ([scale] if fit_scale else [])
        for p in params:
            p.requires_grad_(True)
        opt = torch.optim.Adam(params, lr=self.s.lr)
        window, best = self.s.stop_window, np.inf
        for it in range(iters):
            opt.zero_grad()
            loss, _ = self._loss(fr, orient, transl, local, scale, prev)
            total = loss.sum()
            total.backward()
            opt.step()
            with torch.no_grad():
                scale.clamp_(0.8, 1.25)
            if window and prev is not None and (it + 1) % window == 0:  # a tracked frame converged
                now = float(total.detach())
                if now > best * (1.0 - self.s.stop_tol):
                    break
                best = now
        with torch.no_grad():
            loss, residual = self._loss(fr, orient, transl, local, scale, prev)
        for p in params:
            p.requires_grad_(False)
        return loss, residual

    def _data_loss(self, fr: _Frame, state, scale: float) -> float:
        """The loss of one fitted ``(orient, transl, local)`` without the temporal prior: how well
        it explains the frame, to choose between two fits of it."""
        with torch.no_grad():
            o, t, loc = (x[None] for x in state)
            return float(self._loss(fr, o, t, loc, torch.tensor([scale], dtype=self.dtype))[0][0])

    # -- the flip check --------------------------------------------------------------------------
    def _turned(self, state, scale: float):
        """``state`` (orient, transl, local) as it is and turned 180° about each of its wrist
        frame's axes through its skin's centroid, the joint angles kept: a (4,)-batch of starts."""
        orient, transl, local = state
        with torch.no_grad():
            out, _ = self._posed(orient[None], transl[None], local[None], torch.tensor([scale], dtype=self.dtype))
        c = out.points[0].mean(0).double().numpy()
        R0 = Rotation.from_rotvec(orient.double().numpy())
        R1 = R0 * Rotation.from_rotvec(np.pi * np.vstack([np.zeros(3), np.eye(3)]))  # turns in the hand's own frame
        about = R1 * R0.inv()  # the same turns in the camera frame
        t1 = c + about.apply(transl.double().numpy() - c)
        kw = {"dtype": self.dtype}
        return torch.as_tensor(R1.as_rotvec(), **kw), torch.as_tensor(t1, **kw), local.expand(4, -1, -1).clone()

    def _flip(self, fr: _Frame, state, scale: float):
        """The best of ``state``'s three 180° turns, where, refitted, it explains the frame better
        than ``state`` refitted alike (the same Adam steps, data terms only, no prior) by
        ``flip_margin`` and fits within ``max_residual_m``: ``(state, residual)``, else ``None``."""
        orient, transl, local = self._turned(state, scale)
        sc = torch.full((4,), scale, dtype=self.dtype)
        _, residual = self._optimize(fr, orient, transl, local, sc, self.s.flip_iterations)
        data = [self._data_loss(fr, (orient[k], transl[k], local[k]), scale) for k in range(4)]
        k = 1 + int(np.argmin(data[1:]))
        if data[k] >= self.s.flip_margin * data[0] or float(residual[k]) > self.s.max_residual_m:
            return None
        return (orient[k], transl[k], local[k]), float(residual[k])

    # -- initialisation ------------------------------------------------------------------------
    def _candidates(self, obs: np.ndarray, n: int):
        group = Rotation.create_group("O")
        rots = group * Rotation.identity()
        rots = Rotation.concatenate([rots, rots * Rotation.from_rotvec([np.pi / 4, np.pi / 4 * 0.5, 0.0])])
        rots = rots[: max(1, n)]
        centre = obs.mean(0)
        # the skin's centroid sits ~6 cm along the wrist frame's x (toward the fingers)
        offset = np.array([0.06, 0.0, 0.0])
        transl = centre[None] - rots.apply(offset)
        kw = {"dtype": self.dtype}
        orient = torch.as_tensor(rots.as_rotvec(), **kw)
        local = self._rest_local.expand(len(rots), -1, -1).clone()
        return orient, torch.as_tensor(transl, **kw), local

    def _initialise(self, fr: _Frame, obs: np.ndarray, scale0: float | None):
        s = self.s
        orient, transl, local = self._candidates(obs, s.init_candidates)
        scale = torch.full((len(orient),), 1.0 if scale0 is None else scale0, dtype=self.dtype)
        loss, _ = self._optimize(fr, orient, transl, local, scale, s.init_iterations)
        keep = torch.argsort(loss)[: s.init_keep]
        orient, transl, local, scale = (x[keep].clone() for x in (orient, transl, local, scale))
        loss, residual = self._optimize(fr, orient, transl, local, scale, s.refine_iterations,
                                        fit_scale=scale0 is None and s.fit_scale)  # fmt: skip
        k = int(torch.argmin(loss))
        return orient[k], transl[k], local[k], float(scale[k]), float(residual[k])

    # -- the video -------------------------------------------------------------------------------
    def fit(self, depth: np.ndarray, hand_masks, occluder_masks, *, fps: float, progress=None,
            surfaces=None) -> HandFit:  # fmt: skip
        """Fit every frame of metric ``depth`` (T, H, W) given per-frame hand and occluder masks
        (T, H, W) bool, the video at ``fps``; ``surfaces``: per frame, the object's surface samples
        and outward normals in the camera frame (or ``None`` for a frame without a valid object
        pose), for the penetration term."""
        t0 = time.perf_counter()
        torch.manual_seed(self.seed)
        rng = np.random.default_rng(self.seed)
        s = self.s
        n = len(depth)
        orient_out, transl_out = np.zeros((n, 3)), np.zeros((n, 3))
        local_out = np.repeat(self._rest_local.numpy()[None], n, 0).astype(np.float64)
        valid, residual = np.zeros(n, bool), np.full(n, np.inf)
        method = ["none"] * n
        clouds: list[np.ndarray] = []
        frames: list[_Frame | None] = [None] * n
        states: list[tuple | None] = [None] * n  # each valid frame's fitted (orient, transl, local)
        share = 0.7 if s.backward_pass else 1.0
        scale: float | None = None
        prev = None
        since_init = 0  # tracked frames since the last initialisation
        since_flip = 0  # tracked frames since the last flip check
        for i in range(n):
            hand = hand_masks[i]
            obs = (
                hand_cloud(depth[i], self.K, hand, s.max_observed, rng)
                if hand.sum() >= s.min_pixels
                else np.zeros((0, 3))
            )
            clouds.append(obs)
            if len(obs) < s.min_pixels:
                method[i] = "no_hand"
            else:
                allowed = hand | occluder_masks[i]
                surface = None if surfaces is None else surfaces[i]
                fr = frames[i] = _Frame(obs, hand, allowed, self.K, self.dtype, surface)
                res = np.inf
                if prev is not None:
                    o, t, loc = (x.clone()[None] for x in prev)
                    sc = torch.tensor([scale], dtype=self.dtype)
                    _, r = self._optimize(fr, o, t, loc, sc, s.track_iterations, prev=prev)
                    res, method[i] = float(r[0]), "track"
                    cand = (o[0], t[0], loc[0])
                    since_init += 1
                    since_flip += 1
                    if s.flip_every > 0 and since_flip >= s.flip_every and res <= s.max_residual_m:
                        since_flip = 0
                        turned = self._flip(fr, cand, scale)
                        if turned is not None:
                            cand, res = turned
                            method[i] = "flip"
                periodic = prev is not None and s.reinit_every > 0 and since_init >= s.reinit_every
                if prev is None or res > s.refit_residual_m or periodic:
                    o, t, loc, sc_fit, r = self._initialise(fr, obs, scale)
                    since_init = 0
                    if periodic and res <= s.refit_residual_m:  # both fit: keep the one explaining the frame better
                        if self._data_loss(fr, (o, t, loc), scale) < self._data_loss(fr, cand, scale):
                            cand, res, method[i] = (o, t, loc), r, "reinit"
                    elif r < res:
                        cand, res, method[i] = (o, t, loc), r, "init"
                        scale = sc_fit if scale is None else scale
                residual[i] = res
                if res <= s.max_residual_m:
                    valid[i] = True
                    prev = states[i] = tuple(x.detach().clone() for x in cand)
            if prev is not None:
                orient_out[i], transl_out[i], local_out[i] = (x.numpy() for x in prev)
            if progress is not None:
                progress(share * (i + 1) / n)
        if s.backward_pass and scale is not None:
            # tracked backward from each frame's successor: a frame fitted before the tracker had
            # a good state (the hand entering the view) or after it slipped takes the backward
            # fit where that explains its observation better (data terms, no prior)
            sc = torch.tensor([scale], dtype=self.dtype)
            for i in range(n - 2, -1, -1):
                nxt = states[i + 1]
                if frames[i] is not None and nxt is not None:
                    o, t, loc = (x.clone()[None] for x in nxt)
                    _, r = self._optimize(frames[i], o, t, loc, sc, s.track_iterations, prev=nxt)
                    back = self._data_loss(frames[i], (o[0], t[0], loc[0]), scale)
                    fwd = np.inf if states[i] is None else self._data_loss(frames[i], states[i], scale)
                    turn = 0.0 if states[i] is None else turn_degrees(states[i][0], nxt[0])
                    if (
                        prefer_backward(back, fwd, turn, s.max_wrist_turn_deg_s / fps)
                        and float(r[0]) <= s.max_residual_m
                    ):
                        states[i], residual[i], valid[i], method[i] = (o[0], t[0], loc[0]), float(r[0]), True, "back"
                        orient_out[i], transl_out[i], local_out[i] = (x.numpy() for x in states[i])
                if progress is not None:
                    progress(share + (1 - share) * (n - 1 - i) / max(n - 1, 1))
        if valid.any():  # frames before the first valid one: its state, flagged invalid
            first = int(np.argmax(valid))
            orient_out[:first], transl_out[:first], local_out[:first] = (
                orient_out[first],
                transl_out[first],
                local_out[first],
            )
        scale = 1.0 if scale is None else scale
        with torch.no_grad():
            pose = self.limits.clamp(self.limits.from_local(torch.as_tensor(local_out, dtype=self.dtype)))
        conf = np.where(valid, np.exp(-np.where(np.isfinite(residual), residual, 1.0) / s.residual_scale_m), 0.0)
        hand = HandTrajectory.from_motion(orient_out, transl_out, pose.numpy().astype(np.float64), fps=fps,
                                          frame="camera", valid=valid, confidence=conf, scale=scale)  # fmt: skip
        return HandFit(hand, residual, clouds, method, time.perf_counter() - t0)
