"""Where a hand's MPJPE lives: the wrist's position, the wrist's rotation, or the fingers.

Table III's MPJPE is one number over the 21 keypoints in the world. Split, it says what a refiner
has to mend (measured on the held-out set: after PIOM the fingers' own error is under 10 mm while
the wrist's rotation, which the parse gets 10-30 degrees wrong where the object hides the hand,
holds the rest). Per trajectory, over every frame (as Table III):

* ``wrist_position_mm``: the wrist keypoint's distance to the truth's;
* ``root_relative_mpjpe_mm``: MPJPE with both hands' wrists put at the origin (the wrist's
  rotation still counts);
* ``pa_mpjpe_mm``: MPJPE after each frame's rigid Procrustes alignment of the 21 keypoints onto
  the truth's (rotation and translation; the hand's scale is one per sequence and not aligned):
  the articulation alone.

Only Table III's report (``tasks/piom_report.py``) reads this module, so it is in no stage's key
but the report's.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

#: the decomposition's columns: (key, title)
ERROR_PART_COLUMNS = (
    ("mpjpe_mm", "MPJPE"),
    ("wrist_position_mm", "Wrist position"),
    ("wrist_rotation_deg", "Wrist rotation (deg)"),
    ("root_relative_mpjpe_mm", "Root-relative MPJPE"),
    ("pa_mpjpe_mm", "PA-MPJPE"),
)


def hand_error_parts(keypoints: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """The parts of the error of ``keypoints`` (T, 21, 3) m against ``truth`` (T, 21, 3), in mm."""
    k, g = np.asarray(keypoints, dtype=np.float64), np.asarray(truth, dtype=np.float64)
    if k.shape != g.shape or k.ndim != 3 or k.shape[1:] != (21, 3):
        raise ValueError(f"hand_error_parts wants two (T, 21, 3) keypoint arrays, got {k.shape} and {g.shape}")
    wrist = np.linalg.norm(k[:, 0] - g[:, 0], axis=-1)
    kr, gr = k - k[:, :1], g - g[:, :1]
    root = np.linalg.norm(kr - gr, axis=-1).mean(1)
    kc, gc = k - k.mean(1, keepdims=True), g - g.mean(1, keepdims=True)
    pa = np.empty(len(k))
    for t in range(len(k)):
        rot, _ = Rotation.align_vectors(gc[t], kc[t])  # the rotation taking this frame's estimate onto the truth
        pa[t] = np.linalg.norm(rot.apply(kc[t]) - gc[t], axis=-1).mean()
    return {
        "wrist_position_mm": float(wrist.mean() * 1e3),
        "root_relative_mpjpe_mm": float(root.mean() * 1e3),
        "pa_mpjpe_mm": float(pa.mean() * 1e3),
    }


def error_parts_table(frame: pd.DataFrame, order: list[str], names: dict[str, str], reversed_deg: float = 90.0) -> str:
    """Markdown: per variant the mean of each :data:`ERROR_PART_COLUMNS` over every sequence, and over
    the sequences whose parse did not turn the wrist more than ``reversed_deg`` (a reversed parse
    is stage 3's failure, which no refiner of small errors is expected to mend). ``frame`` has a
    row per variant and sequence (``variant``, ``object_id``, ``strategy``, ``seed`` and the
    columns), the parse's rows under ``variant == "Parsed"``."""
    cols = [k for k, _ in ERROR_PART_COLUMNS]
    key = ["object_id", "strategy", "seed"]
    parsed = frame[frame.variant == "Parsed"].set_index(key)["wrist_rotation_deg"]
    kept = parsed[parsed <= reversed_deg].index
    kept_rows = frame.set_index(key).index.isin(kept)
    lines = []
    for title, part in (("every sequence", frame), (f"the {len(kept)} not reversed", frame[kept_rows])):
        mean = part.groupby("variant")[cols].mean().reindex(order)
        lines += [f"| Variant ({title}) | " + " | ".join(t for _, t in ERROR_PART_COLUMNS) + " |",
                  "|" + "---|" * (len(cols) + 1)]  # fmt: skip
        for v, r in mean.iterrows():
            cells = ("—" if not np.isfinite(x) else f"{x:.2f}" for x in r)
            lines.append(f"| {names.get(v, v)} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines).rstrip()
