"""``mono-sim``: a stand-in for a monocular video-depth network (e.g. DAV / Depth Anything).

It reads the rendered depth and degrades it the way such a network errs: one unknown scale
and shift per sequence, blurred depth edges, noise, and frame-to-frame scale flicker. Where
the render saw nothing, a network still predicts something: the far background value.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter

from gen2real.config.schema import MonoSimConfig


def emulate_network_depth(depth: np.ndarray, cfg: MonoSimConfig, seed: int) -> tuple[np.ndarray, dict]:
    """(T, H, W) float32 relative depth from true depth (T, H, W) metres; and what was planted."""
    rng = np.random.default_rng(seed)
    scale = float(rng.uniform(*cfg.scale_range))
    shift = float(rng.uniform(*cfg.shift_range))
    flicker = 1.0 + rng.normal(0.0, cfg.flicker, len(depth))
    out = np.empty_like(depth, dtype=np.float32)
    for t, d in enumerate(depth):
        valid = d > 0
        filled = np.where(valid, d, d[valid].max() if valid.any() else 1.0)
        if cfg.blur_px > 0:
            filled = gaussian_filter(filled, cfg.blur_px)
        noisy = filled * (1.0 + rng.normal(0.0, cfg.noise, filled.shape))
        out[t] = (scale * flicker[t] * noisy + shift).astype(np.float32)
    return out, {"scale": scale, "shift": shift, "flicker": flicker.tolist()}
