"""The retargeting figure: fingertip error per frame (per tip and mean), above renders of the
retargeted robot hand over the object at a few frames."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def retarget_figure(path: Path, times: np.ndarray, tip_error_per_tip: np.ndarray, tip_names, renders: np.ndarray,
                    render_frames: list[int], title: str) -> None:  # fmt: skip
    """``tip_error_per_tip`` (T, K) metres; ``renders`` (N, H, W, 3) at ``render_frames``."""
    n = max(len(renders), 1)
    fig = plt.figure(figsize=(max(8.0, 2.6 * n), 6.2), constrained_layout=True)
    gs = fig.add_gridspec(2, n, height_ratios=[1.0, 1.1])
    ax = fig.add_subplot(gs[0, :])
    mm = tip_error_per_tip * 1e3
    for k, name in enumerate(tip_names):
        ax.plot(times, mm[:, k], lw=1.0, alpha=0.75, label=name)
    ax.plot(times, mm.mean(1), color="black", lw=2.0, label="mean")
    for f in render_frames:
        ax.axvline(times[f], color="grey", ls=":", lw=1.0)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("fingertip error (mm)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(ncol=6, fontsize=8, loc="upper left")
    for i, img in enumerate(renders):
        a = fig.add_subplot(gs[1, i])
        a.imshow(img)
        a.set_title(f"t = {times[render_frames[i]]:.2f} s ({mm[render_frames[i]].mean():.1f} mm)", fontsize=9)
        a.axis("off")
    fig.savefig(path, dpi=90)
    plt.close(fig)


def retarget_overview(path: Path, T_world_camera: np.ndarray, mesh, scene_config, robot, record, T_world_object,
                      render_frames: int) -> None:  # fmt: skip
    """The retarget stage's figure: fingertip errors over time beside ``render_frames`` frames of
    the robot hand over the object, seen from the Scene's camera.

    Args:
        T_world_camera: (4, 4) the Scene's camera.
        mesh: the object's ``(vertices (V, 3) m, faces (F, 3))``.
        record: the RobotTrajectoryRecord.
        T_world_object: (T, 4, 4) the object poses of the demonstration.
    """
    from gen2real.robot.render import render_robot_over_object

    T = len(record.times)
    frames = sorted({round(x) for x in np.linspace(0, T - 1, render_frames + 2)[1:-1]} or {0})
    poses = [(T_world_object[f], record.T_world_wrist[f], dict(zip(record.joint_names, record.joints[f], strict=True)))
             for f in frames]  # fmt: skip
    if robot.model_path.suffix.lower() == ".urdf":  # no floating wrist to pose: the plot alone
        renders, frames = np.zeros((0, 1, 1, 3), np.uint8), []
    else:
        renders = render_robot_over_object(robot.model_path, mesh, scene_config, T_world_camera, poses)
    per_tip = np.linalg.norm(record.tips - record.tip_targets, axis=-1)
    retarget_figure(path, record.times, per_tip, record.tip_names, renders, frames,
                    f"{record.object_id}: {record.method} → {record.robot} ({record.demo_source})")  # fmt: skip
