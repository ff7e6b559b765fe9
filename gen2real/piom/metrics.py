"""What PIOM is judged by (the paper's Table III, plus two physical measures), in millimetres.

Trajectory errors against GroundTruth (:func:`gen2real.perception.quality.perception_quality`:
MPJPE of the 21 keypoints, ADD-S, the Fréchet distances of the wrist's and the object centroid's
paths, and the jerk errors), over **every** frame: a trajectory is used downstream whole, so a
frame the parse could not observe counts with the estimate it holds (the PerceptionReport, by
contrast, scores the parse on its valid frames).

Physical measures of a trajectory on its own (its hand against its own object pose):

* ``penetration_mm``: per frame the deepest skin point inside the object, averaged over frames;
* ``contact_distance_mm``: for each finger in contact in the GroundTruth (a skin point of its
  distal segment within ``contact_m`` of the surface), the distance of that segment's nearest
  skin point to the surface (absolute: inside counts too), averaged over those fingers and frames.
"""

from __future__ import annotations

import numpy as np
import torch

from gen2real.perception.quality import perception_quality
from gen2real.trajectory import HandTrajectory, ObjectTrajectory

#: the metrics of Table III, in its column order (key in the metrics, column title)
TABLE_III_COLUMNS = (
    ("mpjpe_mm", "MPJPE"),
    ("add_s_mm", "ADD-S"),
    ("fd_hand_mm", "FD (hand)"),
    ("fd_object_mm", "FD (obj)"),
    ("jerk_hand_mm", "JK (hand)"),
    ("jerk_object_mm", "JK (obj)"),
    ("penetration_mm", "Penetration"),
    ("contact_distance_mm", "Contact dist."),
)


def trajectory_errors(
    hand: HandTrajectory,
    obj: ObjectTrajectory,
    gt_hand: HandTrajectory,
    gt_obj: ObjectTrajectory,
    model_points: np.ndarray,
) -> dict[str, float]:
    """MPJPE, ADD-S, FD and jerk errors (mm) over every frame, and the wrist's mean rotation error
    (degrees: a hand fitted reversed or turned over shows as ~180, which no refiner of small errors
    is expected to mend)."""
    from scipy.spatial.transform import Rotation

    ones = np.ones(hand.frames, bool)
    turn = Rotation.from_rotvec(hand.global_orient).inv() * Rotation.from_rotvec(gt_hand.global_orient)
    q = perception_quality(hand.keypoints, ones, obj.T_object, ones, gt_hand.keypoints, gt_obj.T_object, model_points)
    return {
        "mpjpe_mm": q["mpjpe_world_mm"],
        "add_s_mm": q["add_s_mm"],
        "fd_hand_mm": q["fd_hand_mm"],
        "fd_object_mm": q["fd_object_mm"],
        "jerk_hand_mm": q["jerk_hand_mm"],
        "jerk_object_mm": q["jerk_object_mm"],
        "fingertip_error_mm": q["fingertip_error_mm"],
        "wrist_rotation_deg": float(np.degrees(np.mean(turn.magnitude()))),
    }


def _distal_points(hand_model) -> list[torch.Tensor]:
    """Per finger (thumb..little), the skin point indices on its distal segment."""
    cap = hand_model.point_capsule
    return [torch.nonzero(cap == 3 * f + 2).flatten() for f in range(5)]


def signed_distances(hand: HandTrajectory, obj: ObjectTrajectory, sdf, hand_model) -> np.ndarray:
    """(T, V) signed distance (m, < 0 inside) of each skin point to the object under its own pose."""
    from gen2real.piom.physics import object_distances, skin_points

    return object_distances(skin_points(hand, hand_model), obj, sdf)


def physical_metrics(
    hand: HandTrajectory,
    obj: ObjectTrajectory,
    sdf,
    hand_model,
    gt_hand: HandTrajectory | None = None,
    gt_obj: ObjectTrajectory | None = None,
    contact_m: float = 0.005,
) -> dict[str, float | None]:
    """Penetration depth and, with GroundTruth, the contact distance of its touching fingers (mm)."""
    d = signed_distances(hand, obj, sdf, hand_model)
    out: dict[str, float | None] = {
        "penetration_mm": float(np.maximum(-d.min(1), 0.0).mean() * 1e3),
        "penetration_max_mm": float(max(-d.min(), 0.0) * 1e3),
        "contact_distance_mm": None,
    }
    if gt_hand is not None and gt_obj is not None:
        dg = signed_distances(gt_hand, gt_obj, sdf, hand_model)
        near, near_gt = [], []
        for idx in _distal_points(hand_model):
            i = idx.numpy()
            near.append(np.abs(d[:, i]).min(1))
            near_gt.append(dg[:, i].min(1))
        near, touching = np.stack(near, 1), np.stack(near_gt, 1) <= contact_m
        out["contact_fingers"] = int(touching.sum())
        out["contact_distance_mm"] = float(near[touching].mean() * 1e3) if touching.any() else None
    return out


def jerk_mm(x: np.ndarray) -> float:
    """Mean norm of the third difference of a path (T, ..., 3) in mm per frame³ (a trajectory's own jerk)."""
    if len(x) < 4:
        return 0.0
    j = np.linalg.norm(np.diff(np.asarray(x), n=3, axis=0), axis=-1)
    return float(j.mean() * 1e3)


def table_iii_goals(mean) -> list[dict]:
    """Issue 15's goals for Table III, each with its figure and whether it is met: ``mean`` is the
    table (a pandas frame, variant → column means) with rows ``Parsed`` and ``full`` and any ablations."""
    import math

    if "Parsed" not in mean.index or "full" not in mean.index:
        return []
    p, f = mean.loc["Parsed"], mean.loc["full"]

    def cut(col):
        return 1.0 - f[col] / p[col] if p[col] > 0 else math.nan

    goals = [
        ("hand MPJPE ≤ 10 mm", f"{f.mpjpe_mm:.2f} mm", f.mpjpe_mm <= 10.0),
        ("hand jerk error cut by ≥ 70 %", f"{100 * cut('jerk_hand_mm'):.0f} %", cut("jerk_hand_mm") >= 0.7),
        ("penetration depth cut by ≥ 50 %", f"{100 * cut('penetration_mm'):.0f} %", cut("penetration_mm") >= 0.5),
        ("ADD-S lower than Parsed", f"{f.add_s_mm:.2f} vs {p.add_s_mm:.2f} mm", f.add_s_mm < p.add_s_mm),
        ("FD (hand) lower than Parsed", f"{f.fd_hand_mm:.2f} vs {p.fd_hand_mm:.2f} mm", f.fd_hand_mm < p.fd_hand_mm),
        (
            "FD (obj) lower than Parsed",
            f"{f.fd_object_mm:.2f} vs {p.fd_object_mm:.2f} mm",
            f.fd_object_mm < p.fd_object_mm,
        ),
    ]
    for v in mean.index:
        if v.startswith("no_"):  # the ablations (not a row of the full model's own, such as before its physics step)
            r = mean.loc[v]
            goals.append((f"{v} worse than PIOM on MPJPE", f"{r.mpjpe_mm:.2f} vs {f.mpjpe_mm:.2f} mm",
                          r.mpjpe_mm > f.mpjpe_mm))  # fmt: skip
    return [{"goal": g, "figure": x, "met": bool(m)} for g, x, m in goals]
