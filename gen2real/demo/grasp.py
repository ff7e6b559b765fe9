"""Human grasp synthesis: optimize the hand model's pose on the object for a strategy.

Energy (all in the object frame, metres), minimised by Adam over a batch of restarts:

* contact   - each of the strategy's fingertips touches the named part (distance of the
  nearest fingertip-pad skin point to the part's surface samples);
* penetration - no skin point inside the object (signed distance of the convex parts; for an
  ``outer_only`` part also of the part's convex hull, so a mug's body is wrapped, not entered);
* closure   - the contact normals cancel (|sum n_i|^2, a force-closure proxy as in
  DexGraspNet, Wang et al. 2023);
* approach  - the palm faces along the approach direction, the wrist on the approach side;
* palm      - (power grasps) the palm centre within 3 cm of the part;
* level     - (power grasps from the side of a ``level_wrap`` strategy) the open fingers within
  ``grasp.side_level_deg`` of level: the hand wraps a standing body, not along it;
* middle    - (the same grasps of a body :data:`TALL_RATIO` times taller than wide whose part is
  centred over 1 cm below the object's middle, its surface samples' mean kept 2 cm inside the part)
  the fingertips' mean height at most 1 cm below that middle: a tall box held below its centre of
  mass tips over in the hand (the sugar box, its body centred 22 mm low: 66 % ground-truth replay
  held low, 98 % at its middle). Only there: the mustard bottle's body is centred on its middle,
  and held to it within 1 cm or from below it replayed at 38 % and 58 %, not 96 %;
* table     - nothing below the table plane;
* limits    - the joint limits of :class:`~gen2real.hand.JointLimits`; a small pose prior.

The best restart is returned with its figures: penetration depth (exact, from the parts),
fingertips in contact, and the share of contacts on the named part.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import roma
import torch

from gen2real.config.schema import GraspConfig
from gen2real.demo.language import GraspStrategy
from gen2real.errors import Gen2RealError
from gen2real.hand import FINGERS, HandModel, JointLimits
from gen2real.hand.topology import FINGER_ORDER
from gen2real.objects.sdf import GridSDF, convex_parts_sdf


class GraspSynthesisError(Gen2RealError, RuntimeError):
    """No restart produced an acceptable grasp (says which figure failed)."""


#: energy weights (metres squared for distances); see the module docstring
WEIGHTS = {
    "contact": 400.0,
    "penetration": 3000.0,
    "closure": 0.05,
    "approach": 2.0,
    "palm": 300.0,
    "table": 3000.0,
    "limits": 1.0,
    "prior": 0.002,
    "level": 50.0,
    "middle": 3000.0,
}
#: a body at least this many times taller than wide is held at its middle height (``middle``)
TALL_RATIO = 1.5


@dataclass(frozen=True)
class Grasp:
    """A human grasp in the object frame."""

    global_orient: np.ndarray  # (3,) axis-angle, object frame
    pose: np.ndarray  # (45,) MANO pose
    transl: np.ndarray  # (3,) wrist position, object frame
    strategy: GraspStrategy
    metrics: dict


def _pad_points(model: HandModel) -> dict[str, torch.Tensor]:
    """Indices of each finger's distal-capsule skin points (its pad and tip)."""
    out = {}
    for finger in FINGER_ORDER:
        distal = FINGERS[finger][0][-1]
        caps = [i for i, c in enumerate(model.capsules) if c[0] == distal]
        out[finger] = torch.nonzero(torch.isin(model.point_capsule, torch.tensor(caps))).flatten()
    return out


def _frame_from_approach(approach: np.ndarray, angle: float) -> np.ndarray:
    """Wrist rotation whose palm normal (-z) is ``approach`` and fingers (+x) at ``angle``."""
    z = -approach / np.linalg.norm(approach)
    ref = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(z, ref)
    u /= np.linalg.norm(u)
    v = np.cross(z, u)
    x = np.cos(angle) * u + np.sin(angle) * v
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def synthesize_grasp(
    strategy: GraspStrategy,
    parts,
    surface: tuple[np.ndarray, np.ndarray],
    table_height: float,
    seed: int,
    cfg: GraspConfig | None = None,
    model: HandModel | None = None,
) -> Grasp:
    """Optimize a grasp for ``strategy`` on the object.

    Args:
        strategy: part, approach direction and fingers to use.
        parts: convex collision parts (object frame) for the signed distance.
        surface: ``(points (M, 3), normals (M, 3))`` sampled on the object mesh (object frame).
        table_height: the table plane's height in the object frame (z).
        seed: seeds the restarts.
    """
    cfg = cfg or GraspConfig()
    model = model or HandModel()
    dtype = model.dtype
    limits = JointLimits(dtype=dtype)
    pts, nrm = surface
    on_part = strategy.part.surface_mask(pts, nrm)
    if on_part.sum() < 20:
        raise GraspSynthesisError(f"part {strategy.part.name!r} of {strategy.object_id} holds no mesh surface")
    keep_out = list(parts)
    if strategy.part.outer_only:  # grasp around the outside: the part's hull is solid to the hand
        import trimesh

        hull = trimesh.convex.convex_hull(pts[on_part])
        keep_out.append((np.asarray(hull.vertices), np.asarray(hull.faces)))
    sdf = GridSDF(keep_out, dtype=dtype)
    rng = np.random.default_rng(seed)
    sel = np.flatnonzero(on_part)
    if len(sel) > cfg.max_part_points:  # nearest-neighbour cost grows with the samples
        sel = np.sort(rng.choice(sel, cfg.max_part_points, replace=False))
    part_pts = torch.as_tensor(pts[sel], dtype=dtype)
    part_nrm = torch.as_tensor(nrm[sel], dtype=dtype)
    centre = pts[on_part].mean(axis=0)
    approach = np.asarray(strategy.approach)
    extent = np.abs((pts[on_part] - centre) @ approach).max()
    B = cfg.restarts

    power = strategy.grasp_type == "power"
    # a power grasp from the side wraps the body: its fingers kept near level (both senses)
    level = (strategy.level_wrap and power and cfg.side_level_deg > 0
             and abs(approach[2]) < 0.5 * np.linalg.norm(approach))  # fmt: skip
    # initial hands: palm facing the part from the approach side, fingers at spread angles
    if level:  # _frame_from_approach's angle 0 and pi are level fingers for a level approach
        spread = np.radians(cfg.side_level_deg)
        angles = np.where(np.arange(B) % 2 == 0, 0.0, np.pi) + rng.uniform(-spread, spread, B)
    else:
        angles = (np.arange(B) / B) * 2 * np.pi + rng.uniform(0, 2 * np.pi / B)
    start = centre.copy()  # where the palm starts, in front of the part
    ext, z = np.ptp(pts, axis=0), pts[on_part, 2]
    mid = float(np.clip(pts[:, 2].mean(), z.min() + 0.02, z.max() - 0.02))  # the object's middle height
    # a level wrap of a tall body whose part lies low starts, and stays, at the middle (``middle``)
    middle = level and ext[2] >= TALL_RATIO * ext[:2].max() and mid - centre[2] > 0.01
    if middle:
        start[2] = mid
    R0 = np.stack([_frame_from_approach(approach, a) for a in angles])
    palm_offset = np.array([0.07, 0.0, -0.025])  # palm centre in the wrist frame
    t0 = start[None] - approach[None] * (extent + 0.03) - np.einsum("bij,j->bi", R0, palm_offset)
    go = roma.rotmat_to_rotvec(torch.as_tensor(R0, dtype=dtype)).clone().requires_grad_(True)
    tr = torch.as_tensor(t0, dtype=dtype).clone().requires_grad_(True)
    used = set(strategy.fingers)
    flex = torch.tensor([0.15 if f in used else 0.45 for f in FINGER_ORDER], dtype=dtype)
    finger_of_joint = torch.zeros(15, dtype=dtype)
    for i, f in enumerate(FINGER_ORDER):
        for j in FINGERS[f][0]:
            finger_of_joint[j - 1] = flex[i]
    local0 = torch.zeros((B, 15, 3), dtype=dtype)
    local0[..., 1] = finger_of_joint * limits.hi[:, 1]
    pose = limits.from_local(local0).clone().requires_grad_(True)
    pads = _pad_points(model)
    used_pads = [pads[f] for f in FINGER_ORDER if f in used]
    a_t = torch.as_tensor(approach, dtype=dtype)
    sin_level = float(np.sin(np.radians(cfg.side_level_deg)))
    w = WEIGHTS
    opt = torch.optim.Adam(
        [
            {"params": [go], "lr": cfg.lr},
            {"params": [tr], "lr": cfg.lr * 0.5},
            {"params": [pose], "lr": cfg.lr * 2},
        ]
    )

    def energy(final: bool = False):
        out = model(go, pose, tr)
        P = out.points  # (B, N, 3)
        d_skin = sdf(P)  # (B, N)
        e_pen = (torch.relu(-d_skin) ** 2).sum(-1)
        contact_d, normals = [], []
        for idx in used_pads:
            q = P[:, idx]  # (B, k, 3)
            dist = torch.cdist(q, part_pts[None].expand(B, -1, -1))  # (B, k, M)
            dmin, arg = dist.reshape(B, -1).min(dim=-1)
            contact_d.append(dmin)
            normals.append(part_nrm[arg % part_pts.shape[0]])
        contact_d = torch.stack(contact_d, dim=-1)  # (B, F)
        e_contact = (contact_d**2).sum(-1)
        e_closure = torch.stack(normals, dim=1).sum(1).square().sum(-1)
        palm_normal = -out.rotations[:, 0, :, 2]
        palm_centre = out.joints[:, 0] + (out.rotations[:, 0] @ torch.as_tensor(palm_offset, dtype=dtype))
        e_approach = (1.0 - (palm_normal * a_t).sum(-1)) + 10.0 * torch.relu(
            ((palm_centre - torch.as_tensor(centre, dtype=dtype)) * a_t).sum(-1) + 0.0
        ) ** 2
        e_table = (torch.relu(table_height + 0.002 - P[..., 2]) ** 2).sum(-1)
        if power:  # a power grasp holds the part against the palm
            d_palm = torch.cdist(palm_centre[:, None], part_pts[None].expand(B, -1, -1))[:, 0].min(dim=-1).values
            e_palm = torch.relu(d_palm - 0.03) ** 2
        else:
            e_palm = torch.zeros_like(e_table)
        # the open fingers' direction (the wrist frame's x) within side_level_deg of level
        e_level = torch.relu(out.rotations[:, 0, 2, 0].abs() - sin_level) ** 2 if level else torch.zeros_like(e_table)
        if middle:  # the fingertips' grip not below the middle height
            grip_z = torch.cat([P[:, idx, 2] for idx in used_pads], dim=1).mean(-1)
            e_middle = torch.relu(start[2] - 0.01 - grip_z) ** 2
        else:
            e_middle = torch.zeros_like(e_table)
        e_lim = limits.penalty(pose)
        e_prior = pose.square().sum(-1)
        total = (
            w["contact"] * e_contact
            + w["penetration"] * e_pen
            + w["closure"] * e_closure
            + w["approach"] * e_approach
            + w["table"] * e_table
            + w["limits"] * e_lim
            + w["prior"] * e_prior
            + w["palm"] * e_palm
            + w["level"] * e_level
            + w["middle"] * e_middle
        )
        return total, contact_d

    for _ in range(cfg.iterations):
        opt.zero_grad()
        total, _ = energy()
        total.sum().backward()
        opt.step()
        with torch.no_grad():  # stay within the joint limits
            pose.copy_(limits.clamp(pose))

    with torch.no_grad():
        total, contact_d = energy()
        out = model(go, pose, tr)
    # exact figures per restart, from the convex parts (not the grid)
    from scipy.spatial import cKDTree

    part_tree = cKDTree(pts[on_part])
    results = []
    for b in range(B):
        P = out.points[b].numpy().astype(np.float64)
        d = convex_parts_sdf(parts, P)
        pen = float(max(0.0, -d.min()))
        tips_in_contact = 0
        tips_on_part = 0
        for f in FINGER_ORDER:
            q = P[pads[f].numpy()]
            dq = convex_parts_sdf(parts, q)
            if np.min(np.abs(dq)) < cfg.contact_tolerance or dq.min() < 0:
                tips_in_contact += 1
                if part_tree.query(q)[0].min() < cfg.contact_tolerance + 0.003:  # touching the part's surface
                    tips_on_part += 1
        below = float(max(0.0, table_height - P[:, 2].min()))
        ok = pen < cfg.max_penetration and tips_in_contact >= 3 and below < 0.003
        results.append((not ok, -tips_on_part, float(total[b]), b, pen, tips_in_contact, tips_on_part, below))
    results.sort()
    bad, _, e, b, pen, n_contact, n_on_part, below = results[0]
    metrics = {
        "energy": e,
        "penetration_mm": pen * 1e3,
        "tips_in_contact": n_contact,
        "tips_on_part": n_on_part,
        "on_part_fraction": n_on_part / max(n_contact, 1),
        "below_table_mm": below * 1e3,
        "restart": b,
        "acceptable_restarts": sum(1 for r in results if not r[0]),
        "mean_contact_distance_mm": float(contact_d[b].mean()) * 1e3,
    }
    if bad:
        raise GraspSynthesisError(
            f"no acceptable grasp for {strategy.object_id}/{strategy.name} after {B} restarts: best has "
            f"penetration {pen * 1e3:.1f} mm (max {cfg.max_penetration * 1e3:.0f}), "
            f"{n_contact} fingertips in contact (need 3), {below * 1e3:.1f} mm below the table"
        )
    return Grasp(
        global_orient=go[b].detach().numpy().astype(np.float64),
        pose=pose[b].detach().numpy().astype(np.float64),
        transl=tr[b].detach().numpy().astype(np.float64),
        strategy=strategy,
        metrics=metrics,
    )
