"""Quality of a parsed trajectory against the synthetic demonstrator's GroundTruth: evaluation
code, run by its own task after the align stage, never by a stage to make its output.

All in millimetres, as the paper's Table III, over the frames the parse marks valid:

* **MPJPE** (Ionescu et al. 2014): mean distance of the 21 keypoints, in the world frame and
  root-relative (each hand's wrist subtracted first).
* **ADD-S** (symmetric average distance; Hinterstoisser et al. 2012): for every mesh point under
  the true pose, the distance to the nearest mesh point under the parsed pose, averaged.
* **FD**: discrete Fréchet distance (Eiter & Mannila 1994) between the parsed and true paths of
  the wrist (hand) and of the object's centroid (its surface samples' mean: on the symmetry axis
  of a symmetric object, so a spin about it does not count).
* **JK**: mean norm of the difference of the parsed and true third finite differences per frame
  (mm per frame³), keypoint-averaged for the hand, of the centroid for the object: the parse's
  excess high-frequency motion.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def frechet(a: np.ndarray, b: np.ndarray) -> float:
    """Discrete Fréchet distance of two paths (N, D) and (M, D), by dynamic programming."""
    d = np.linalg.norm(a[:, None] - b[None], axis=-1)
    n, m = d.shape
    ca = np.full((n, m), np.inf)
    ca[0, 0] = d[0, 0]
    for i in range(1, n):
        ca[i, 0] = max(ca[i - 1, 0], d[i, 0])
    for j in range(1, m):
        ca[0, j] = max(ca[0, j - 1], d[0, j])
    for i in range(1, n):
        for j in range(1, m):
            ca[i, j] = max(min(ca[i - 1, j], ca[i - 1, j - 1], ca[i, j - 1]), d[i, j])
    return float(ca[-1, -1])


def add_s(model: np.ndarray, T_est: np.ndarray, T_true: np.ndarray) -> float:
    """ADD-S of one pose pair (metres)."""
    est = model @ T_est[:3, :3].T + T_est[:3, 3]
    true = model @ T_true[:3, :3].T + T_true[:3, 3]
    return float(cKDTree(est).query(true)[0].mean())


def _jerk(x: np.ndarray) -> np.ndarray:
    return np.diff(x, n=3, axis=0)


def perception_quality(keypoints: np.ndarray, hand_valid: np.ndarray, T_object: np.ndarray, object_valid: np.ndarray,
                       gt_keypoints: np.ndarray, gt_T_object: np.ndarray, model_points: np.ndarray,
                       T_world_camera: np.ndarray | None = None, gt_T_world_camera: np.ndarray | None = None) -> dict:  # fmt: skip  # noqa: E501
    """Metrics (mm) and per-frame errors of a parsed hand + object against GroundTruth; with the
    estimated and true cameras, the camera's error too (translation mm, rotation °: what the
    alignment left of the drift)."""
    hv, ov = np.asarray(hand_valid, bool), np.asarray(object_valid, bool)
    kp, gk = np.asarray(keypoints), np.asarray(gt_keypoints)
    per_joint = np.linalg.norm(kp - gk, axis=-1)  # (T, 21)
    rel = np.linalg.norm((kp - kp[:, :1]) - (gk - gk[:, :1]), axis=-1)
    adds = np.asarray([add_s(model_points, a, b) for a, b in zip(T_object, gt_T_object, strict=True)])
    mm = 1000.0

    def masked_mean(x, m):
        return float(x[m].mean() * mm) if m.any() else float("nan")

    def jerk_error(x, y, m):
        ok = m[3:] & m[2:-1] & m[1:-2] & m[:-3]
        e = np.linalg.norm(_jerk(x) - _jerk(y), axis=-1)
        e = e.mean(-1) if e.ndim > 1 else e
        return float(e[ok].mean() * mm) if ok.any() else float("nan")

    # the object's path: its surface samples' centroid, not its mesh origin (a can's origin may sit
    # off its axis, so a spin about the axis, which ADD-S rightly ignores, would move the origin)
    c = np.asarray(model_points).mean(0)
    obj_pos = np.einsum("tij,j->ti", T_object[:, :3, :3], c) + T_object[:, :3, 3]
    gt_obj_pos = np.einsum("tij,j->ti", gt_T_object[:, :3, :3], c) + gt_T_object[:, :3, 3]
    camera = {}
    if T_world_camera is not None and gt_T_world_camera is not None:
        E = np.linalg.inv(np.asarray(gt_T_world_camera)) @ np.asarray(T_world_camera)
        cos = np.clip((np.trace(E[:, :3, :3], axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
        t_err, r_err = np.linalg.norm(E[:, :3, 3], axis=1) * mm, np.degrees(np.arccos(cos))
        camera = {"camera_error_mm": float(t_err.mean()), "camera_error_mm_max": float(t_err.max()),
                  "camera_error_deg": float(r_err.mean()), "camera_error_deg_max": float(r_err.max())}  # fmt: skip
    return {
        **camera,
        "mpjpe_world_mm": masked_mean(per_joint.mean(1), hv),
        "mpjpe_root_relative_mm": masked_mean(rel.mean(1), hv),
        "fingertip_error_mm": masked_mean(per_joint[:, 16:].mean(1), hv),
        "wrist_error_mm": masked_mean(per_joint[:, 0], hv),
        "add_s_mm": masked_mean(adds, ov),
        "object_translation_error_mm": masked_mean(np.linalg.norm(obj_pos - gt_obj_pos, axis=-1), ov),
        "fd_hand_mm": frechet(kp[hv, 0], gk[hv, 0]) * mm if hv.any() else float("nan"),
        "fd_object_mm": frechet(obj_pos[ov], gt_obj_pos[ov]) * mm if ov.any() else float("nan"),
        "jerk_hand_mm": jerk_error(kp, gk, hv),
        "jerk_object_mm": jerk_error(obj_pos, gt_obj_pos, ov),
        "hand_valid_fraction": float(hv.mean()),
        "object_valid_fraction": float(ov.mean()),
        "per_frame": {
            "mpjpe_mm": (per_joint.mean(1) * mm).tolist(),
            "add_s_mm": (adds * mm).tolist(),
            "object_centroid": obj_pos.tolist(),
            "gt_object_centroid": gt_obj_pos.tolist(),
        },
    }


def quality_figure(path, times, wrist, gt_wrist, obj_pos, gt_obj_pos, mpjpe_mm, adds_mm, hand_valid, object_valid,
                   title: str) -> None:  # fmt: skip
    """Parsed vs GroundTruth wrist and object paths (x, y, z over time) and per-frame errors."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    for k, (c, name) in enumerate(zip("rgb", "xyz", strict=True)):
        ax[0, 0].plot(times, gt_wrist[:, k] * 100, c, lw=1, alpha=0.5)
        ax[0, 0].plot(times, wrist[:, k] * 100, c + "--", lw=1.2, label=f"{name}")
        ax[0, 1].plot(times, gt_obj_pos[:, k] * 100, c, lw=1, alpha=0.5)
        ax[0, 1].plot(times, obj_pos[:, k] * 100, c + "--", lw=1.2, label=f"{name}")
    ax[0, 0].set(title="wrist (solid: GroundTruth, dashed: parsed)", ylabel="cm")
    ax[0, 1].set(title="object centroid (solid: GroundTruth, dashed: parsed)", ylabel="cm")
    ax[0, 0].legend(fontsize=7)
    for a, err, valid, name in ((ax[1, 0], mpjpe_mm, hand_valid, "MPJPE"), (ax[1, 1], adds_mm, object_valid, "ADD-S")):
        err = np.asarray(err)
        a.plot(times, np.where(valid, err, np.nan), "k", lw=1.2)
        inval = ~np.asarray(valid, bool)
        if inval.any():
            a.scatter(np.asarray(times)[inval], err[inval], s=8, c="tab:red", label="invalid frame")
            a.legend(fontsize=7)
        a.set(title=f"{name} per frame", ylabel="mm", xlabel="s")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report_against_ground_truth(it, gt, mesh, seed: int, figure=None) -> tuple[dict, dict]:
    """The PerceptionReport of a parsed InteractionTrajectory record ``it`` against a GroundTruth
    record ``gt`` (the hand and object as rendered): its metrics (NaN becomes None: a metric with
    no frame to measure on) and its per-frame errors; ``figure``: where to save the plot.

    Raises:
        ValueError: the two have different frame counts.
    """
    import math

    from gen2real.perception.object_track import sample_model

    if len(gt.times) != len(it.times):
        raise ValueError(f"GroundTruth has {len(gt.times)} frames, the parsed trajectory {len(it.times)}")
    model_pts, _ = sample_model(*mesh, 2000, seed)
    q = perception_quality(it.hand.keypoints, it.hand.valid, it.object.T_object, it.object.valid,
                           gt.hand_rendered.keypoints, gt.object_rendered.T_object, model_pts, it.T_world_camera,
                           gt.T_world_camera)  # fmt: skip
    per_frame = q.pop("per_frame")
    q["defects_on"] = any(float(v) > 0 for v in gt.defects.values())
    metrics = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in q.items()}
    if figure is not None:
        quality_figure(figure, it.times, it.hand.transl, gt.hand_rendered.transl,
                       np.asarray(per_frame["object_centroid"]), np.asarray(per_frame["gt_object_centroid"]),
                       per_frame["mpjpe_mm"], per_frame["add_s_mm"], it.hand.valid, it.object.valid,
                       f"{it.object_id}: parsed vs GroundTruth")  # fmt: skip
    return metrics, per_frame
