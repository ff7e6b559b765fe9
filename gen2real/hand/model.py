"""A MANO-topology human hand of the project's own: bones, kinematics and a capsule skin.

Reference: MANO (Romero, Tzionas, Black, SIGGRAPH Asia 2017) for the topology and pose
convention; the bone lengths are adult averages (phalanges after Buryanov & Kotiuk 2010,
palm after the ANSUR hand dimensions), rounded. It departs from MANO in having no blend
shapes: the skin is capsules around the bones, so it is exact to differentiate and cheap.

Wrist frame (right hand): +x along the middle finger, +y toward the thumb, +z out of the
back of the hand (the palm faces -z). Units: metres and radians. Every function takes any
leading batch shape ``(...)``, typically ``(B, T)``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import roma
import torch

from gen2real.hand.topology import FINGER_ORDER, FINGERS, PARENTS, TIP_PARENTS

# --- rest geometry (flat hand) --------------------------------------------------------------
_ROOTS = {  # first joint of each finger, wrist frame
    "index": (0.0880, 0.0250, 0.0),
    "middle": (0.0920, 0.0040, 0.0),
    "ring": (0.0870, -0.0150, -0.002),
    "little": (0.0790, -0.0330, -0.005),
    "thumb": (0.0250, 0.0200, -0.012),
}
_SPLAY_DEG = {"index": 6.0, "middle": 0.0, "ring": -5.0, "little": -12.0}
_THUMB_DIR = np.array([0.62, 0.72, -0.30]) / np.linalg.norm([0.62, 0.72, -0.30])
_BONES = {  # root→2nd joint, 2nd→3rd, 3rd→tip
    "index": (0.0400, 0.0235, 0.0215),
    "middle": (0.0445, 0.0270, 0.0230),
    "ring": (0.0415, 0.0265, 0.0225),
    "little": (0.0330, 0.0190, 0.0205),
    "thumb": (0.0460, 0.0320, 0.0300),
}
_RADII = {
    "index": (0.0095, 0.0085, 0.0078),
    "middle": (0.0097, 0.0087, 0.0079),
    "ring": (0.0092, 0.0082, 0.0075),
    "little": (0.0084, 0.0075, 0.0069),
    "thumb": (0.0125, 0.0105, 0.0095),
}
_PALM_RADIUS = 0.0125


def finger_direction(finger: str) -> np.ndarray:
    """Unit direction of a finger's bones in the flat rest pose."""
    if finger == "thumb":
        return _THUMB_DIR.copy()
    a = math.radians(_SPLAY_DEG[finger])
    return np.array([math.cos(a), math.sin(a), 0.0])


def rest_geometry() -> tuple[np.ndarray, np.ndarray]:
    """``(joints (16, 3), tips (5, 3))`` of the flat rest pose at unit shape, wrist at 0."""
    joints = np.zeros((16, 3))
    tips = np.zeros((5, 3))
    for finger in FINGER_ORDER:
        chain, tip = FINGERS[finger]
        d = finger_direction(finger)
        p = np.asarray(_ROOTS[finger], dtype=np.float64)
        joints[chain[0]] = p
        for k, length in enumerate(_BONES[finger]):
            p = p + length * d
            if k + 1 < len(chain):
                joints[chain[k + 1]] = p
            else:
                tips[tip - 16] = p
    return joints, tips


def _capsule_specs() -> list:
    """Skin capsules ``(frame joint, end a, end b, radius)``; an end is ``("joint", i)``,
    ``("tip", i)`` or ``("fixed", xyz in the frame)``."""
    caps = []  # (frame j, a-kind, b-kind, radius); a/b are ('joint', idx) / ('tip', idx) / ('fixed', xyz)
    for f in FINGER_ORDER:
        chain, tip = FINGERS[f]
        ends = [("joint", c) for c in chain[1:]] + [("tip", tip - 16)]
        for k, j in enumerate(chain):
            caps.append((j, ("joint", j), ends[k], _RADII[f][k]))
    for f in ("index", "middle", "ring", "little"):
        root = FINGERS[f][0][0]
        start = np.array([0.012, 0.45 * _ROOTS[f][1], -0.004])
        caps.append((0, ("fixed", start), ("joint", root), _PALM_RADIUS))
    caps.append((0, ("joint", FINGERS["index"][0][0]), ("joint", FINGERS["little"][0][0]), _PALM_RADIUS))
    caps.append(
        (
            0,
            ("fixed", np.array([0.006, 0.024, -0.006])),
            ("fixed", np.array([0.006, -0.026, -0.006])),
            0.016,
        )
    )
    return caps


@functools.cache
def _skin_samples(n_points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(capsule index, axial u, unit direction)`` of ``n_points`` skin samples; cached, since
    the farthest-point thinning costs seconds and depends only on the count."""
    joints, tips = rest_geometry()
    caps = _capsule_specs()

    def rest_point(spec):
        kind, v = spec
        return joints[v] if kind == "joint" else tips[v] if kind == "tip" else np.asarray(v)

    # Over-sample the capsules by area, keep the points on the outer skin of the rest pose
    # (not buried in a neighbouring capsule), then thin to n_points by farthest-point sampling.
    ends = [(rest_point(a), rest_point(b), r) for _, a, b, r in caps]
    areas = np.asarray([2 * math.pi * r * np.linalg.norm(pb - pa) + 4 * math.pi * r * r for pa, pb, r in ends])
    n_candidates = 6 * n_points
    counts = np.maximum(8, np.round(n_candidates * areas / areas.sum()).astype(int))
    cap_idx, u, dirs = [], [], []
    golden = math.pi * (3.0 - math.sqrt(5.0))
    for c, ((pa, pb, r), n) in enumerate(zip(ends, counts, strict=True)):
        e = (pb - pa) / max(np.linalg.norm(pb - pa), 1e-9)
        n1 = np.cross(e, [0.0, 0.0, 1.0])
        if np.linalg.norm(n1) < 1e-6:
            n1 = np.cross(e, [0.0, 1.0, 0.0])
        n1 /= np.linalg.norm(n1)
        n2 = np.cross(e, n1)
        length = np.linalg.norm(pb - pa)
        n_cyl = round(n * length / (length + 2 * r))
        n_cap = n - n_cyl
        for i in range(n_cyl):  # cylinder: golden-angle spiral along the axis
            phi = i * golden
            cap_idx.append(c)
            u.append((i + 0.5) / n_cyl)
            dirs.append(math.cos(phi) * n1 + math.sin(phi) * n2)
        for i in range(n_cap):  # both end caps: a Fibonacci sphere split by the axis
            z = 1.0 - 2.0 * (i + 0.5) / n_cap
            rho = math.sqrt(max(0.0, 1.0 - z * z))
            cap_idx.append(c)
            u.append(1.0 if z > 0 else 0.0)
            dirs.append(z * e + rho * (math.cos(i * golden) * n1 + math.sin(i * golden) * n2))
    cap_idx, u, dirs = np.asarray(cap_idx), np.asarray(u), np.asarray(dirs)
    A = np.stack([ends[c][0] for c in cap_idx])
    B = np.stack([ends[c][1] for c in cap_idx])
    R = np.asarray([ends[c][2] for c in cap_idx])
    pts = A + u[:, None] * (B - A) + R[:, None] * dirs
    outer = np.ones(len(pts), dtype=bool)
    for pa, pb, r in ends:  # buried: more than 1 mm inside any capsule
        ab = pb - pa
        t = np.clip(((pts - pa) @ ab) / max(ab @ ab, 1e-12), 0.0, 1.0)
        outer &= np.linalg.norm(pts - (pa + t[:, None] * ab), axis=1) > r - 1e-3
    keep = np.flatnonzero(outer)
    if len(keep) < n_points:
        raise ValueError(f"hand skin has only {len(keep)} outer points; ask for fewer than {n_points}")
    from gen2real.open3d_serial import o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts[keep]))
    picked = np.asarray(cloud.farthest_point_down_sample(n_points).points)
    lookup = {tuple(np.round(p, 12)): i for i, p in zip(keep, pts[keep], strict=True)}
    sel = np.asarray([lookup[tuple(np.round(p, 12))] for p in picked])
    return cap_idx[sel], u[sel], dirs[sel]


@dataclass(frozen=True)
class HandShape:
    """Shape held fixed over a sequence: global ``scale`` (...,) and ``finger_scale`` (..., 5)
    (thumb, index, middle, ring, little) multiplying that finger's bone lengths."""

    scale: torch.Tensor
    finger_scale: torch.Tensor

    @classmethod
    def neutral(cls, batch: tuple[int, ...] = (), dtype=torch.float32, device=None) -> HandShape:
        return cls(torch.ones(batch, dtype=dtype, device=device), torch.ones((*batch, 5), dtype=dtype, device=device))


@dataclass(frozen=True)
class HandOutput:
    """Posed hand, world frame. Shapes with leading batch ``(...)``."""

    joints: torch.Tensor  # (..., 16, 3)
    keypoints: torch.Tensor  # (..., 21, 3), MANO order
    points: torch.Tensor  # (..., N, 3) capsule-skin surface points
    rotations: torch.Tensor | None  # (..., 16, 3, 3) joint frames (world ← rest-aligned); None for MANO


def _joint_finger() -> list[int | None]:
    """Finger index (into FINGER_ORDER) of each joint, None for the wrist."""
    out: list[int | None] = [None] * 16
    for i, f in enumerate(FINGER_ORDER):
        for j in FINGERS[f][0]:
            out[j] = i
    return out


class HandModel:
    """Differentiable forward kinematics and capsule skin of the hand.

    Args:
        n_points: number of skin surface points (fixed; MANO has 778 vertices).
        dtype: ``torch.float32`` or ``torch.float64``.
    """

    def __init__(self, n_points: int = 778, dtype: torch.dtype = torch.float32, device=None):
        self.dtype, self.device, self.n_points = dtype, device, n_points
        joints, tips = rest_geometry()
        self._finger_of = _joint_finger()
        kw = {"dtype": dtype, "device": device}
        # Offsets from each joint's parent (rest); the wrist's is its own position (0).
        offsets = np.zeros((16, 3))
        for j in range(1, 16):
            offsets[j] = joints[j] - joints[PARENTS[j]]
        self.rest_joints = torch.as_tensor(joints, **kw)
        self.rest_tips = torch.as_tensor(tips, **kw)
        self._offsets = torch.as_tensor(offsets, **kw)
        self._tip_offsets = torch.as_tensor(tips - joints[list(TIP_PARENTS)], **kw)
        # scale index per offset: finger roots move with the palm (global scale only)
        self._offset_finger = [None if (j == 0 or PARENTS[j] == 0) else self._finger_of[j] for j in range(16)]
        self._build_skin(joints, tips)

    # -- skin ---------------------------------------------------------------------------------
    def _build_skin(self, joints: np.ndarray, tips: np.ndarray) -> None:
        caps = _capsule_specs()
        self._capsules = caps
        cap_idx, u, dirs = _skin_samples(self.n_points)
        kw = {"dtype": self.dtype, "device": self.device}
        self._pt_capsule = torch.as_tensor(cap_idx, dtype=torch.long, device=self.device)
        self._pt_u = torch.as_tensor(u, **kw)
        self._pt_dir = torch.as_tensor(dirs, **kw)
        self._cap_frame = torch.as_tensor([c[0] for c in caps], dtype=torch.long, device=self.device)
        self._cap_radius = torch.as_tensor([c[3] for c in caps], **kw)

    # -- kinematics ---------------------------------------------------------------------------
    def _scaled_offsets(self, shape: HandShape) -> tuple[torch.Tensor, torch.Tensor]:
        s = shape.scale[..., None, None]  # (..., 1, 1)
        fs = shape.finger_scale  # (..., 5)
        one = torch.ones_like(fs[..., :1])
        per_joint = torch.stack(
            [one[..., 0] if f is None else fs[..., f] for f in self._offset_finger], dim=-1
        )  # (..., 16)
        offsets = self._offsets * s * per_joint[..., None]
        tip_scale = fs[..., [FINGER_ORDER.index(f) for f in FINGER_ORDER]]  # (..., 5) thumb..little
        tip_offsets = self._tip_offsets * s * tip_scale[..., None]
        return offsets, tip_offsets

    def forward(
        self,
        global_orient: torch.Tensor,
        pose: torch.Tensor,
        transl: torch.Tensor,
        shape: HandShape | None = None,
        with_points: bool = True,
    ) -> HandOutput:
        """Pose the hand.

        Args:
            global_orient: (..., 3) axis-angle of the wrist frame in the world.
            pose: (..., 45) axis-angles of joints 1..15 relative to their parents (MANO order).
            transl: (..., 3) world position of the wrist joint (metres).
            shape: hand shape, broadcastable to the batch (default: neutral).
        """
        batch = global_orient.shape[:-1]
        if shape is None:
            shape = HandShape.neutral(dtype=global_orient.dtype, device=global_orient.device)
        shape = HandShape(shape.scale.expand(batch), shape.finger_scale.expand((*batch, 5)))
        offsets, tip_offsets = self._scaled_offsets(shape)
        local = roma.rotvec_to_rotmat(torch.cat([global_orient[..., None, :], pose.reshape(*batch, 15, 3)], dim=-2))
        rots: list[torch.Tensor] = [local[..., 0, :, :]]
        pos: list[torch.Tensor] = [transl]
        for j in range(1, 16):
            p = PARENTS[j]
            rots.append(rots[p] @ local[..., j, :, :])
            pos.append(pos[p] + (rots[p] @ offsets[..., j, :, None])[..., 0])
        R = torch.stack(rots, dim=-3)  # (..., 16, 3, 3)
        J = torch.stack(pos, dim=-2)  # (..., 16, 3)
        tp = list(TIP_PARENTS)
        tips = J[..., tp, :] + (R[..., tp, :, :] @ tip_offsets[..., None])[..., 0]
        keypoints = torch.cat([J, tips], dim=-2)
        points = self._skin(R, J, tips, offsets, shape) if with_points else J[..., :0, :]
        return HandOutput(joints=J, keypoints=keypoints, points=points, rotations=R)

    __call__ = forward

    def _skin(self, R, J, tips, offsets, shape: HandShape) -> torch.Tensor:
        """World positions of the skin points (..., N, 3)."""
        # Capsule endpoints in world: joints/tips from FK, palm fixed points through the wrist frame.
        s = shape.scale[..., None]
        ends_a, ends_b = [], []
        for frame, a, b, _ in self._capsules:
            for spec, out in ((a, ends_a), (b, ends_b)):
                kind, v = spec
                if kind == "joint":
                    out.append(J[..., v, :])
                elif kind == "tip":
                    out.append(tips[..., v, :])
                else:
                    local = torch.as_tensor(v, dtype=J.dtype, device=J.device) * s
                    out.append(J[..., frame, :] + (R[..., frame, :, :] @ local[..., None])[..., 0])
        A = torch.stack(ends_a, dim=-2)  # (..., C, 3)
        B = torch.stack(ends_b, dim=-2)
        c = self._pt_capsule
        Rf = R[..., self._cap_frame[c], :, :]  # (..., N, 3, 3)
        d = (Rf @ self._pt_dir[..., None])[..., 0]
        radius = self._cap_radius[c] * shape.scale[..., None]
        base = A[..., c, :] + self._pt_u[:, None] * (B[..., c, :] - A[..., c, :])
        return base + radius[..., None] * d

    # -- conveniences --------------------------------------------------------------------------
    def zeros(self, batch: tuple[int, ...] = ()) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Zero ``(global_orient, pose, transl)`` for a batch."""
        kw = {"dtype": self.dtype, "device": self.device}
        return torch.zeros((*batch, 3), **kw), torch.zeros((*batch, 45), **kw), torch.zeros((*batch, 3), **kw)

    def skin_normals(self, out: HandOutput) -> torch.Tensor:
        """(..., N, 3) outward unit normals of the skin points of a posed hand (not for MANO)."""
        Rf = out.rotations[..., self._cap_frame[self._pt_capsule], :, :]
        return (Rf @ self._pt_dir[..., None])[..., 0]

    @property
    def point_capsule(self) -> torch.Tensor:
        """(N,) index of the capsule each skin point lies on."""
        return self._pt_capsule

    @property
    def capsule_radii(self) -> torch.Tensor:
        return self._cap_radius

    @property
    def capsules(self) -> list:
        """``(frame joint, end a, end b, radius)`` per capsule (for rendering)."""
        return list(self._capsules)

    def capsule_segments(self, out: HandOutput, shape: HandShape | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """World endpoints ``(A, B)`` (..., C, 3) of every skin capsule of a posed hand."""
        batch = out.joints.shape[:-2]
        if shape is None:
            shape = HandShape.neutral(dtype=out.joints.dtype, device=out.joints.device)
        s = shape.scale.expand(batch)[..., None]
        tips = out.keypoints[..., 16:, :]
        ends_a, ends_b = [], []
        for frame, a, b, _ in self._capsules:
            for spec, lst in ((a, ends_a), (b, ends_b)):
                kind, v = spec
                if kind == "joint":
                    lst.append(out.joints[..., v, :])
                elif kind == "tip":
                    lst.append(tips[..., v, :])
                else:
                    local = torch.as_tensor(v, dtype=out.joints.dtype, device=out.joints.device) * s
                    lst.append(out.joints[..., frame, :] + (out.rotations[..., frame, :, :] @ local[..., None])[..., 0])
        return torch.stack(ends_a, dim=-2), torch.stack(ends_b, dim=-2)
