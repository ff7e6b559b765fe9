"""A contact sheet: a grid of a video's frames, for a person to look at."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def contact_sheet(frames: np.ndarray, cols: int = 4, rows: int = 3) -> np.ndarray:
    """(rows*H, cols*W, 3) uint8 grid of evenly spaced frames of ``frames`` (T, H, W, 3)."""
    n = min(len(frames), cols * rows)
    idx = np.linspace(0, len(frames) - 1, n).round().astype(int)
    h, w = frames.shape[1:3]
    sheet = np.zeros((rows * h, cols * w, 3), dtype=np.uint8)
    for k, i in enumerate(idx):
        r, c = divmod(k, cols)
        sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = frames[i]
    return sheet


def save_contact_sheet(frames: np.ndarray, path: Path, cols: int = 4, rows: int = 3) -> None:
    from PIL import Image

    Image.fromarray(contact_sheet(frames, cols, rows)).save(path, format="PNG")
