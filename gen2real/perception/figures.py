"""Figures of the perception stages: the parsed masks and keypoints, the camera's motion."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def parse_figure(path: Path, rgb, hand_masks, object_masks, keypoints, valid, K, frames: int = 4) -> None:
    """A few frames with the hand mask (red), the object mask (green) and the fitted keypoints.

    Args:
        rgb: (T, H, W, 3) uint8 frames.
        hand_masks, object_masks: (T, H, W) bool.
        keypoints: (T, 21, 3) m in the camera frame.
        valid: (T,) bool; invalid frames draw their keypoints grey.
        K: (3, 3) intrinsics.
    """
    from PIL import Image, ImageDraw

    from artifacts_schema.video import HAND_EDGES

    idx = sorted({round(x) for x in np.linspace(0, len(rgb) - 1, frames)})
    tiles = []
    for i in idx:
        img = rgb[i].astype(np.float32)
        img[hand_masks[i]] = 0.5 * img[hand_masks[i]] + [110, 0, 0]
        img[object_masks[i]] = 0.5 * img[object_masks[i]] + [0, 110, 0]
        im = Image.fromarray(np.clip(img, 0, 255).astype(np.uint8))
        draw = ImageDraw.Draw(im)
        kp = keypoints[i]
        uv = np.stack([K[0, 0] * kp[:, 0] / kp[:, 2] + K[0, 2], K[1, 1] * kp[:, 1] / kp[:, 2] + K[1, 2]], 1)
        colour = (255, 255, 0) if valid[i] else (128, 128, 128)
        for a, b in HAND_EDGES:
            draw.line([tuple(uv[a]), tuple(uv[b])], fill=colour, width=1)
        draw.text((3, 3), f"frame {i}{'' if valid[i] else ' (invalid)'}", fill=(255, 255, 255))
        tiles.append(np.asarray(im))
    Image.fromarray(np.concatenate(tiles, 1)).save(path)


def camera_motion_figure(path: Path, times: np.ndarray, T_cam0_cam: np.ndarray) -> None:
    """The camera's translation (mm) and rotation (deg) against its first frame over time (s)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.spatial.transform import Rotation

    fig, ax = plt.subplots(1, 2, figsize=(9, 3.2))
    for k, c in enumerate("rgb"):
        ax[0].plot(times, T_cam0_cam[:, k, 3] * 1000, c, label="xyz"[k])
    ax[0].set(title="camera translation vs first frame (KISS-ICP)", xlabel="s", ylabel="mm")
    ax[0].legend(fontsize=7)
    ax[1].plot(times, np.degrees(Rotation.from_matrix(T_cam0_cam[:, :3, :3]).magnitude()), "k")
    ax[1].set(title="camera rotation vs first frame", xlabel="s", ylabel="deg")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
