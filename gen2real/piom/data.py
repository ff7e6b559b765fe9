"""PIOM's training data: trajectory pairs, the paper's perturbations and augmentations, and batches.

A :class:`Poses` holds one sequence's hand and object (numpy, world frame). A :class:`Pair` is a
training example: the ``target`` (GroundTruth, the demonstrator's clean plan) and either a parsed
``source`` (fine-tuning: the real stages' output) or none (pretraining: :func:`perturb` makes one
afresh every epoch). :class:`ObjectAsset` is what a batch needs of each object: surface points, their
farthest-point centres and the signed-distance grid of the penetration loss.

Perturbations (the paper's "Gaussian noise on poses, accumulated drift, relative pose bias with
slight jitter, and noise on the hand joint angle"), plus invalid frames, which the parse marks and
holds (an invalid frame repeats the last valid estimate). Their sizes: :class:`PIOMPerturbConfig`,
or :func:`measure_perturbation` of parsed pairs (what the parse stage really gets wrong).

Augmentations (applied alike to source and target): a uniform SO(3) rotation, a 0.2 m Gaussian
translation, a synchronised hand-object scaling, and a temporal resampling ×0.7-1.3 (positions
and joint angles interpolated linearly, rotations by slerp, validity by nearest neighbour).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cache

import numpy as np
import torch
from scipy.spatial.transform import Rotation, Slerp

from gen2real.hand.limits import JointLimits
from gen2real.hand.topology import FINGER_ORDER, FINGERS
from gen2real.piom.configuration import PIOMAugmentConfig, PIOMPerturbConfig
from gen2real.piom.modeling import PoseBatch
from gen2real.trajectory import HandTrajectory, ObjectTrajectory


@dataclass(frozen=True, eq=False)
class Poses:
    """One sequence's hand and object poses over T frames (float64, one frame of reference)."""

    wrist_t: np.ndarray  # (T, 3)
    wrist_R: np.ndarray  # (T, 3, 3)
    joints: np.ndarray  # (T, 45)
    object_t: np.ndarray  # (T, 3)
    object_R: np.ndarray  # (T, 3, 3)
    hand_valid: np.ndarray  # (T,) bool: the hand was observed
    object_valid: np.ndarray  # (T,) bool: the object was observed
    hand_scale: float = 1.0
    object_scale: float = 1.0

    @property
    def frames(self) -> int:
        return len(self.wrist_t)

    @classmethod
    def from_trajectories(cls, hand: HandTrajectory, obj: ObjectTrajectory) -> Poses:
        if hand.frames != obj.frames:
            raise ValueError(f"hand ({hand.frames} frames) and object ({obj.frames}) disagree")
        return cls(
            hand.transl.copy(),
            Rotation.from_rotvec(hand.global_orient).as_matrix(),
            hand.pose.copy(),
            obj.T_object[:, :3, 3].copy(),
            obj.T_object[:, :3, :3].copy(),
            hand.valid.copy(),
            obj.valid.copy(),
            float(hand.scale),
        )

    def trajectories(
        self,
        fps: float,
        frame: str = "world",
        like_hand: HandTrajectory | None = None,
        like_object: ObjectTrajectory | None = None,
    ) -> tuple[HandTrajectory, ObjectTrajectory]:
        """The hand (keypoints by forward kinematics) and the object as the library's types; validity
        and confidence taken from ``like_*`` when given (a refined trajectory keeps its source's)."""
        T = np.repeat(np.eye(4)[None], self.frames, axis=0)
        T[:, :3, :3] = _orthonormal(self.object_R)
        T[:, :3, 3] = self.object_t
        orient = Rotation.from_matrix(_orthonormal(self.wrist_R)).as_rotvec()
        hv = like_hand.valid if like_hand is not None else self.hand_valid
        hc = like_hand.confidence if like_hand is not None else None
        hand = HandTrajectory.from_motion(
            orient, self.wrist_t, self.joints, fps=fps, frame=frame, valid=hv, confidence=hc, scale=self.hand_scale
        )
        ov = like_object.valid if like_object is not None else self.object_valid
        of = like_object.fitness if like_object is not None else None
        return hand, ObjectTrajectory(T, fps, frame, ov, of)

    def take(self, idx: np.ndarray) -> Poses:
        """Frames ``idx`` (nearest-neighbour resampling / cropping)."""
        return replace(
            self,
            wrist_t=self.wrist_t[idx],
            wrist_R=self.wrist_R[idx],
            joints=self.joints[idx],
            object_t=self.object_t[idx],
            object_R=self.object_R[idx],
            hand_valid=self.hand_valid[idx],
            object_valid=self.object_valid[idx],
        )


def _orthonormal(R: np.ndarray) -> np.ndarray:
    """The nearest rotation of each (..., 3, 3) matrix (SVD), for float32 round trips."""
    u, _, vt = np.linalg.svd(R)
    u = u.copy()
    u[..., :, 2] *= np.sign(np.linalg.det(u @ vt))[..., None]
    return u @ vt


@dataclass(frozen=True, eq=False)
class Pair:
    """A training example: ``target`` poses, and the parsed ``source`` (None: perturb the target)."""

    object_id: str
    target: Poses
    source: Poses | None = None
    name: str = ""


@dataclass(frozen=True, eq=False)
class ObjectAsset:
    """One object's points (object frame, scale 1), their farthest-point centres and its SDF."""

    object_id: str
    points: np.ndarray  # (M, 3) float32
    centres: np.ndarray  # (K, 3) float32
    sdf: object  # callable: torch (..., 3) object-frame points → (...,) signed distance, m


def object_asset(
    object_id: str, vertices: np.ndarray, faces: np.ndarray, n_points: int, n_centres: int, sdf=None, seed: int = 0
) -> ObjectAsset:
    """Surface samples of the mesh and their farthest-point sampling (open3d)."""
    from gen2real.geometry.sampling import farthest_point_indices
    from gen2real.perception.object_track import sample_model

    pts = sample_model(vertices, faces, n_points, seed)[0].astype(np.float32)
    return ObjectAsset(object_id, pts, pts[farthest_point_indices(pts, n_centres)], sdf)


# -- perturbations ------------------------------------------------------------------------------
def _rot_noise(rng: np.random.Generator, sigma: float, shape: tuple[int, ...]) -> np.ndarray:
    return Rotation.from_rotvec(rng.normal(0.0, sigma, (*shape, 3)).reshape(-1, 3)).as_matrix().reshape(*shape, 3, 3)


def _walk(rng: np.random.Generator, sigma_end: float, n: int, dim: int = 3) -> np.ndarray:
    """A random walk from 0 whose end has standard deviation ``sigma_end``."""
    steps = rng.normal(0.0, sigma_end / np.sqrt(max(n - 1, 1)), (n, dim))
    steps[0] = 0.0
    return np.cumsum(steps, axis=0)


def invalid_frames(rng: np.random.Generator, n: int, fraction: float, burst: int) -> np.ndarray:
    """(n,) bool, about ``fraction`` of the frames invalid in runs of 1..``burst`` (frame 0 stays valid)."""
    valid = np.ones(n, bool)
    want = round(fraction * n)
    while (~valid).sum() < want:
        length = int(rng.integers(1, burst + 1))
        start = int(rng.integers(1, max(n - length, 2)))
        valid[start : start + length] = False
    valid[0] = True
    return valid


def _held(v: np.ndarray) -> np.ndarray:
    """Frame index each frame takes its value from: itself if valid, else the last valid frame
    (the first valid one before it); all frames when none is valid."""
    if v.all() or not v.any():
        return np.arange(len(v))
    last = np.maximum.accumulate(np.where(v, np.arange(len(v)), -1))
    return np.where(last < 0, np.flatnonzero(v)[0], last)


def hold_invalid(p: Poses) -> Poses:
    """Invalid frames repeat the last valid estimate (the first valid one before it), as the parse does."""
    h, o = _held(p.hand_valid), _held(p.object_valid)
    return replace(
        p,
        wrist_t=p.wrist_t[h],
        wrist_R=p.wrist_R[h],
        joints=p.joints[h],
        object_t=p.object_t[o],
        object_R=p.object_R[o],
    )


#: the perturbation's sizes (PIOMPerturbConfig fields) that ``scale`` multiplies
PERTURBATION_SIZES = (
    "wrist_noise_m",
    "wrist_noise_rad",
    "object_noise_m",
    "object_noise_rad",
    "drift_m",
    "drift_rad",
    "bias_m",
    "bias_rad",
    "joint_noise_rad",
    "joint_bias_rad",
)


@cache
def _flexion_frames() -> tuple[np.ndarray, np.ndarray]:
    """Per joint (15): its flexion axis in MANO's pose space (3,) and its upper flexion limit."""
    lim = JointLimits(torch.float64)
    return lim.frames.numpy()[:, :, 1], lim.hi.numpy()[:, 1]


def _finger_joints(finger: str) -> list[int]:
    """The indices (0..14) of ``finger``'s three joints in the 15 of the 45-D pose, root to tip."""
    return [j - 1 for j in FINGERS[finger][0]]


def flexion(joints: np.ndarray) -> np.ndarray:
    """(..., 45) MANO pose → (..., 15) each joint's flexion toward the palm (rad, the anatomical
    frame of :class:`gen2real.hand.limits.JointLimits`)."""
    axes, _ = _flexion_frames()
    return np.einsum("...jk,jk->...j", joints.reshape(*joints.shape[:-1], 15, 3), axes)


def curl_fingers(joints: np.ndarray, curls: dict[str, float], rng: np.random.Generator) -> np.ndarray:
    """(T, 45) with each finger in ``curls`` flexed further by that many rad in all, shared among its
    three joints at random (Dirichlet weights) and kept within each joint's flexion limit: the parse's
    gross finger error, an unseen finger fitted curled into the palm, constant over the clip."""
    axes, hi = _flexion_frames()
    out = joints.copy().reshape(len(joints), 15, 3)
    for finger, total in curls.items():
        idx = _finger_joints(finger)
        for j, share in zip(idx, rng.dirichlet(np.ones(len(idx))), strict=True):
            now = out[:, j] @ axes[j]  # (T,)
            add = np.clip(now + share * total, None, np.maximum(hi[j], now)) - now
            out[:, j] += add[:, None] * axes[j]
    return out.reshape(len(joints), 45)


def perturb(target: Poses, cfg: PIOMPerturbConfig, rng: np.random.Generator) -> Poses:
    """A parsed-looking trajectory made from a clean one with the paper's four perturbations
    (Gaussian pose noise, accumulated drift, relative hand-object bias with jitter, joint-angle
    noise), the parse's gross finger error (:func:`curl_fingers`, ``cfg.finger_curl_*``: our
    addition) and invalid frames held at the last valid estimate; every size, and the curl's
    chance, times one factor drawn from ``cfg.scale`` (when it is a range)."""
    lo, hi = cfg.scale
    f = float(rng.uniform(lo, hi)) if hi > lo else lo  # no draw at a fixed factor: the same stream as before
    if f != 1.0:
        cfg = cfg.model_copy(update={k: getattr(cfg, k) * f for k in PERTURBATION_SIZES})
    n = target.frames
    # Gaussian noise on the poses
    wt = target.wrist_t + rng.normal(0.0, cfg.wrist_noise_m, (n, 3))
    wR = _rot_noise(rng, cfg.wrist_noise_rad, (n,)) @ target.wrist_R
    ot = target.object_t + rng.normal(0.0, cfg.object_noise_m, (n, 3))
    oR = _rot_noise(rng, cfg.object_noise_rad, (n,)) @ target.object_R
    # accumulated drift (the camera / the tracker wandering: hand and object together, and apart)
    common = _walk(rng, cfg.drift_m, n)
    wt = wt + common + _walk(rng, cfg.drift_m * 0.5, n)
    ot = ot + common + _walk(rng, cfg.drift_m * 0.5, n)
    drift_R = Rotation.from_rotvec(_walk(rng, cfg.drift_rad, n)).as_matrix()
    oR = drift_R @ oR
    # relative hand-object bias, with slight jitter
    bias_t = rng.normal(0.0, cfg.bias_m, 3)
    bias_r = rng.normal(0.0, cfg.bias_rad, 3)
    wt = wt + bias_t + rng.normal(0.0, cfg.bias_m * cfg.bias_jitter, (n, 3))
    jitter = rng.normal(0.0, cfg.bias_rad * cfg.bias_jitter, (n, 3))
    wR = Rotation.from_rotvec(bias_r + jitter).as_matrix() @ wR
    # joint angles
    j = target.joints + rng.normal(0.0, cfg.joint_bias_rad, (1, 45)) + rng.normal(0.0, cfg.joint_noise_rad, (n, 45))
    chance = min(1.0, cfg.finger_curl_probability * f)
    if chance > 0.0:  # drawn only when asked: a zero chance leaves the random stream as it was
        picked = rng.random(len(FINGER_ORDER)) < chance
        lo_c, hi_c = cfg.finger_curl_rad
        curls = {name: float(rng.uniform(lo_c, hi_c)) for name, hit in zip(FINGER_ORDER, picked, strict=True) if hit}
        j = curl_fingers(j, curls, rng)
    lo, hi = cfg.invalid_fraction
    hv = invalid_frames(rng, n, float(rng.uniform(lo, hi)), cfg.invalid_burst) & target.hand_valid
    ov = invalid_frames(rng, n, float(rng.uniform(lo, hi)), cfg.invalid_burst) & target.object_valid
    out = Poses(wt, wR, j, ot, oR, hv, ov, target.hand_scale, target.object_scale)
    return hold_invalid(out)


#: median of the chi distribution with 3 degrees of freedom (the length of a standard normal 3-vector)
_CHI3_MEDIAN = 1.5382


def rotation_noise(parsed_R: np.ndarray, true_R: np.ndarray) -> float:
    """rad, the per-axis sigma of the frame-to-frame rotation noise of ``parsed_R`` (T, 3, 3)
    against ``true_R``, from how the error rotation in the body's own frame, E_t = R_t^T R̂_t,
    changes between consecutive frames: with E_t = N_t B (N_t independent isotropic noise, per-axis
    sigma σ; B any constant offset in the body's frame) the step E_t^T E_{t+1} has per-axis sigma
    σ√2, so σ = median |step| / (√2 · median of χ₃). The offset B drops out: a symmetric object
    (a can, a ball) tracked at another of its equivalent rotations, or a hand fitted reversed, is an
    offset, not noise (the absolute geodesic error read 1.27 rad on the fine-tuning set's mostly
    symmetric objects); the median keeps a few frames where the tracker jumps between equivalent
    rotations from counting."""
    if len(parsed_R) < 2:
        return 0.0
    err = np.swapaxes(true_R, 1, 2) @ parsed_R
    step = Rotation.from_matrix(np.swapaxes(err[:-1], 1, 2) @ err[1:]).magnitude()
    return float(np.median(step) / (np.sqrt(2.0) * _CHI3_MEDIAN))


#: the PIOMPerturbConfig fields :func:`measure_perturbation` measures (the rest stay as configured)
MEASURED_PERTURBATION = (
    "wrist_noise_m",
    "object_noise_m",
    "bias_m",
    "drift_m",
    "joint_noise_rad",
    "joint_bias_rad",
    "wrist_noise_rad",
    "object_noise_rad",
    "invalid_fraction",
    "finger_curl_probability",
    "finger_curl_rad",
)
#: rad, a finger whose mean extra flexion (summed over its three joints) exceeds this is counted curled
CURL_MIN_RAD = 0.6
#: degrees of wrist rotation error from which a parsed hand counts as reversed (its fingers not measured)
REVERSED_DEG = 90.0


def measure_perturbation(
    pairs: Sequence[tuple[Poses, Poses]], base: PIOMPerturbConfig, window: int = 7
) -> tuple[PIOMPerturbConfig, dict]:
    """The perturbation sizes of ``(parsed, true)`` pairs: what the parse stage gets wrong.

    Over the valid frames of each pair, the wrist and object position errors are split into a
    slow part (a moving average over ``window`` frames) and the rest: the rest's spread is the
    Gaussian noise, the slow part's mean the bias (hand relative to object) and its change over the
    clip the drift; joint angles likewise (the mean error per joint: bias; the rest: noise); the
    share of invalid frames (the hand's and the object's) gives the range. The rotation noise sizes
    come from the error rotation's frame-to-frame steps (:func:`rotation_noise`). A finger whose mean
    extra flexion exceeds :data:`CURL_MIN_RAD` is curled: their share gives the curl's chance, their
    flexions its range (hands fitted reversed left out). Returns the config and the raw measurements."""
    if not pairs:
        return base, {}
    keys = (
        "wrist_noise",
        "object_noise",
        "drift",
        "bias",
        "joint_noise",
        "joint_bias",
        "wrist_rot",
        "object_rot",
        "invalid",
    )
    acc: dict[str, list[float]] = {k: [] for k in keys}
    curls: list[float] = []  # per finger of each pair: its mean extra flexion, summed over its joints
    kernel = np.ones(window) / window
    for parsed, true in pairs:
        v = parsed.hand_valid & parsed.object_valid & true.hand_valid & true.object_valid
        if v.sum() < 2 * window + 2:  # too few seen frames for a noise apart from the moving average
            continue
        ew = (parsed.wrist_t - true.wrist_t)[v]
        eo = (parsed.object_t - true.object_t)[v]
        rel = ew - eo
        slow_w = np.stack([np.convolve(ew[:, k], kernel, mode="same") for k in range(3)], 1)
        slow_o = np.stack([np.convolve(eo[:, k], kernel, mode="same") for k in range(3)], 1)
        acc["wrist_noise"].append(float((ew - slow_w)[window:-window].std()))
        acc["object_noise"].append(float((eo - slow_o)[window:-window].std()))
        acc["bias"].append(float(np.linalg.norm(rel.mean(0)) / np.sqrt(3)))
        acc["drift"].append(float(np.linalg.norm(slow_o[-window] - slow_o[window]) / np.sqrt(3)))
        ej = (parsed.joints - true.joints)[v]
        acc["joint_bias"].append(float(np.sqrt((ej.mean(0) ** 2).mean())))
        acc["joint_noise"].append(float((ej - ej.mean(0)).std()))
        for name, a, b in (("wrist_rot", parsed.wrist_R, true.wrist_R), ("object_rot", parsed.object_R, true.object_R)):
            acc[name].append(rotation_noise(a[v], b[v]))
        if wrist_rotation_error_deg(parsed, true) <= REVERSED_DEG:  # a reversed hand's fingers are another error
            extra = (flexion(parsed.joints[v]) - flexion(true.joints[v])).mean(0)  # (15,) rad
            curls.extend(float(extra[_finger_joints(f)].sum()) for f in FINGER_ORDER)
        acc["invalid"].append(float(1.0 - min(parsed.hand_valid.mean(), parsed.object_valid.mean())))
    if not acc["wrist_noise"]:
        return base, {}
    m = {k: float(np.median(v)) for k, v in acc.items()}
    worst_invalid = float(max(acc["invalid"]))
    curled = [c for c in curls if c > CURL_MIN_RAD]
    curl = {"finger_curl_probability": len(curled) / len(curls) if curls else 0.0}
    if curled:
        curl["finger_curl_rad"] = (min(curled), max(curled))
    cfg = type(base).model_validate(  # validated: a size that is not a finite one fails here, not in training
        {
            **base.model_dump(),
            "wrist_noise_m": m["wrist_noise"],
            "object_noise_m": m["object_noise"],
            "bias_m": m["bias"],
            "drift_m": m["drift"],
            "joint_noise_rad": m["joint_noise"],
            "joint_bias_rad": m["joint_bias"],
            "wrist_noise_rad": m["wrist_rot"],
            "object_noise_rad": m["object_rot"],
            "invalid_fraction": (0.0, min(0.9, max(worst_invalid, base.invalid_fraction[0]))),
            **curl,
        }
    )
    return cfg, {**m, **curl, "invalid_max": worst_invalid, "pairs": len(acc["wrist_noise"]), "fingers": len(curls)}


# -- augmentations -----------------------------------------------------------------------------
def _resample(p: Poses, u: np.ndarray) -> Poses:
    """``p`` at fractional frame positions ``u`` (linear / slerp; validity nearest)."""
    n = p.frames
    i = np.arange(n)

    def lin(x):
        return np.stack([np.interp(u, i, x[:, k]) for k in range(x.shape[1])], 1)

    near = np.clip(np.rint(u).astype(int), 0, n - 1)
    if n < 2:
        return p.take(near)
    wR = Slerp(i, Rotation.from_matrix(_orthonormal(p.wrist_R)))(u).as_matrix()
    oR = Slerp(i, Rotation.from_matrix(_orthonormal(p.object_R)))(u).as_matrix()
    return replace(
        p,
        wrist_t=lin(p.wrist_t),
        wrist_R=wR,
        joints=lin(p.joints),
        object_t=lin(p.object_t),
        object_R=oR,
        hand_valid=p.hand_valid[near],
        object_valid=p.object_valid[near],
    )


def augment(
    source: Poses, target: Poses, cfg: PIOMAugmentConfig, rng: np.random.Generator, max_frames: int
) -> tuple[Poses, Poses]:
    """The paper's augmentations, one draw applied to both; at most ``max_frames`` (a random window)."""
    n = target.frames
    r = float(rng.uniform(*cfg.time_scale))
    m = max(2, round(n * r))
    u = np.linspace(0.0, n - 1, m)
    source, target = _resample(source, u), _resample(target, u)
    if m > max_frames:
        start = int(rng.integers(0, m - max_frames + 1))
        idx = np.arange(start, start + max_frames)
        source, target = source.take(idx), target.take(idx)
    s = float(rng.uniform(*cfg.scale))
    if cfg.rotation == "so3":
        Q = Rotation.random(random_state=rng).as_matrix()
    elif cfg.rotation == "yaw":
        Q = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi)).as_matrix()
    else:
        Q = np.eye(3)
    c = target.object_t.mean(0)
    shift = rng.normal(0.0, cfg.translation_m, 3)

    def move(p: Poses) -> Poses:
        return replace(
            p,
            wrist_t=(s * (p.wrist_t - c)) @ Q.T + c + shift,
            wrist_R=Q @ p.wrist_R,
            object_t=(s * (p.object_t - c)) @ Q.T + c + shift,
            object_R=Q @ p.object_R,
            hand_scale=p.hand_scale * s,
            object_scale=p.object_scale * s,
        )

    return move(source), move(target)


# -- batches ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Batch:
    """Padded tensors of B pairs: ``source`` / ``target`` poses, ``valid`` (B, T, 2: the source's
    hand and object observed), ``mask`` (B, T: real frames, the target's valid ones), the objects'
    points and centres, one SDF per sequence."""

    source: PoseBatch
    target: PoseBatch
    valid: torch.Tensor
    mask: torch.Tensor
    object_points: torch.Tensor
    object_centres: torch.Tensor
    sdfs: tuple
    object_ids: tuple[str, ...]


def poses_batch(items: Sequence[Poses], T: int) -> PoseBatch:
    """Stack ``items`` padded to ``T`` frames (a padded frame repeats the last one)."""

    def pad(x):
        x = np.asarray(x)
        if len(x) < T:
            x = np.concatenate([x, np.repeat(x[-1:], T - len(x), axis=0)])
        return x

    def stack(name):
        return torch.as_tensor(np.stack([pad(getattr(p, name)) for p in items]), dtype=torch.float32)

    return PoseBatch(
        stack("wrist_t"),
        stack("wrist_R"),
        stack("joints"),
        stack("object_t"),
        stack("object_R"),
        torch.tensor([p.hand_scale for p in items], dtype=torch.float32),
        torch.tensor([p.object_scale for p in items], dtype=torch.float32),
    )


def collate(pairs: Sequence[tuple[Poses, Poses]], assets: Sequence[ObjectAsset]) -> Batch:
    """A batch of ``(source, target)`` pairs of the objects ``assets`` (one per pair)."""
    T = max(t.frames for _, t in pairs)
    mask = torch.zeros((len(pairs), T), dtype=torch.bool)
    valid = torch.zeros((len(pairs), T, 2), dtype=torch.bool)
    for b, (s, t) in enumerate(pairs):
        mask[b, : t.frames] = torch.as_tensor(t.hand_valid & t.object_valid)
        valid[b, : s.frames] = torch.as_tensor(np.stack([s.hand_valid, s.object_valid], 1))
    return Batch(
        poses_batch([s for s, _ in pairs], T),
        poses_batch([t for _, t in pairs], T),
        valid,
        mask,
        torch.as_tensor(np.stack([a.points for a in assets])),
        torch.as_tensor(np.stack([a.centres for a in assets])),
        tuple(a.sdf for a in assets),
        tuple(a.object_id for a in assets),
    )


# -- symmetric objects' targets ----------------------------------------------------------------
def equivalent_target(
    source: Poses, target: Poses, asset: ObjectAsset, iterations: int = 15, tol_m: float = 0.0025
) -> tuple[Poses, np.ndarray]:
    """``target`` with each frame's object pose replaced by the pose nearest the parsed one (in
    ``source``) that puts the object's surface where the true pose puts it.

    A symmetric object (a can, a ball, a box turned half a turn) has many poses with the same
    surface; the parse picks one and the GroundTruth another, and a loss on corresponding mesh
    points then asks the network for a rotation nothing it sees can tell (on the fine-tuning set,
    12 of 16 parsed pairs had a corresponding-point error of 40-375 mm beside an ADD-S of 5-15 mm).
    Per frame, from the parsed pose, damped Gauss-Newton steps of a rigid correction (in the true
    object's frame, rotating about the parsed surface's centroid) bring the mesh points onto the
    true surface (point-to-plane against the object's SDF: a direction the surface does not
    constrain, such as a can's spin, takes no step). Where the mean |distance| stays at or above
    ``tol_m`` the frame is a real error the correction did not bridge (a lost object far off) and
    keeps its true pose. Returns the target and the (T,) mask of frames replaced."""
    import roma

    s = float(target.object_scale)
    pts = torch.as_tensor(asset.points, dtype=torch.float64) * s  # (M, 3) object frame, scaled
    Rp, tp, Rt, tt = (
        torch.as_tensor(x, dtype=torch.float64)
        for x in (source.object_R, source.object_t, target.object_R, target.object_t)
    )
    world = torch.einsum("tij,mj->tmi", Rp, pts) + tp[:, None]  # the parsed surface
    y0 = torch.einsum("tji,tmj->tmi", Rt, world - tt[:, None])  # ... in the true object's frame
    T = len(y0)
    W = torch.eye(3, dtype=torch.float64).repeat(T, 1, 1)  # the correction y ↦ W y + b
    b = torch.zeros((T, 3), dtype=torch.float64)

    def distance(y):
        return asset.sdf((y / s).float()).double() * s

    for _ in range(iterations):
        y = (torch.einsum("tij,tmj->tmi", W, y0) + b[:, None]).requires_grad_(True)
        d = distance(y)
        (n,) = torch.autograd.grad(d.sum(), y)  # the surface normals there
        y, d = y.detach(), d.detach()
        c = y.mean(1, keepdim=True)
        J = torch.cat([torch.cross(y - c, n, dim=-1), n], -1)  # (T, M, 6): d(distance)/d(ω, τ)
        H = J.transpose(1, 2) @ J
        H = H + 1e-3 * H.diagonal(dim1=1, dim2=2).mean(-1)[:, None, None] * torch.eye(6, dtype=H.dtype) + 1e-12
        step = -torch.linalg.solve(H, torch.einsum("tmk,tm->tk", J, d))
        dW = roma.rotvec_to_rotmat(step[:, :3])
        W = dW @ W
        b = torch.einsum("tij,tj->ti", dW, b - c[:, 0]) + c[:, 0] + step[:, 3:]
    with torch.no_grad():
        y = torch.einsum("tij,tmj->tmi", W, y0) + b[:, None]
        ok = (distance(y).abs().mean(1) < tol_m).numpy()
        A = Rt @ W @ Rt.transpose(1, 2)  # the correction in the world frame
        R_new = A @ Rp
        t_new = torch.einsum("tij,tj->ti", A, tp - tt) + torch.einsum("tij,tj->ti", Rt, b) + tt
    R_out = np.where(ok[:, None, None], _orthonormal(R_new.numpy()), target.object_R)
    t_out = np.where(ok[:, None], t_new.numpy(), target.object_t)
    return replace(target, object_R=R_out, object_t=t_out), ok


def wrist_rotation_error_deg(parsed: Poses, true: Poses) -> float:
    """Degrees, the mean geodesic angle between the parsed and the true wrist rotation over the
    frames where the parse saw the hand (all frames when it saw none)."""
    v = parsed.hand_valid if parsed.hand_valid.any() else np.ones(parsed.frames, bool)
    turn = np.swapaxes(parsed.wrist_R[v], 1, 2) @ true.wrist_R[v]
    return float(np.degrees(Rotation.from_matrix(turn).magnitude()).mean())


def object_error_m(parsed: Poses, true: Poses, points: np.ndarray) -> float:
    """m, the mean distance between the object's mesh ``points`` (object frame, scale 1) under the
    parsed and under the true pose, over the frames where the parse saw the object (all frames
    when it saw none): a tracker that followed something else shows as tenths of a metre."""
    v = parsed.object_valid if parsed.object_valid.any() else np.ones(parsed.frames, bool)
    pts = np.asarray(points, dtype=np.float64) * float(true.object_scale)
    a = np.einsum("tij,mj->tmi", parsed.object_R[v], pts) + parsed.object_t[v, None]
    b = np.einsum("tij,mj->tmi", true.object_R[v], pts) + true.object_t[v, None]
    return float(np.linalg.norm(a - b, axis=-1).mean())


def usable_pairs(
    pairs: Sequence[Pair],
    max_wrist_error_deg: float,
    max_object_error_m: float = math.inf,
    assets: Mapping[str, ObjectAsset] | None = None,
) -> tuple[list[Pair], list[str]]:
    """``(kept, names left out)``: the parsed pairs whose wrist rotation error is within
    ``max_wrist_error_deg`` (:func:`wrist_rotation_error_deg`) and whose object error is within
    ``max_object_error_m`` (:func:`object_error_m` on the pair's asset in ``assets``; needed when
    the limit is finite), and every clean pair."""
    if math.isfinite(max_object_error_m) and assets is None:
        raise ValueError("usable_pairs: a finite max_object_error_m needs the objects' assets")
    kept, dropped = [], []
    for p in pairs:
        if p.source is not None and (
            wrist_rotation_error_deg(p.source, p.target) > max_wrist_error_deg
            or (
                math.isfinite(max_object_error_m)
                and object_error_m(p.source, p.target, assets[p.object_id].points) > max_object_error_m
            )
        ):
            dropped.append(p.name)
        else:
            kept.append(p)
    return kept, dropped
