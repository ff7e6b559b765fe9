"""``network``: a monocular depth network from a local weights folder (Depth Anything through
``transformers``), predicting relative depth that :mod:`gen2real.depth.align` makes metric.

Nothing is downloaded: the folder must hold the model (``config.json``, weights and the image
processor's ``preprocessor_config.json``), e.g. a saved ``depth-anything/Depth-Anything-V2-Small-hf``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gen2real.errors import MissingResourceError

_HOW = ("Save a Depth Anything model with transformers' save_pretrained() to a folder, "
        "`pip install transformers`, and set depth.weights_path to that folder.")  # fmt: skip


class DepthNetwork:
    """Relative depth (T, H, W) for RGB frames (T, H, W, 3) from a local model."""

    def __init__(self, weights_path: str | None):
        if not weights_path:
            raise MissingResourceError(f"depth.backend=network needs depth.weights_path. {_HOW}")
        path = Path(weights_path).expanduser()
        if not (path / "config.json").is_file():
            raise MissingResourceError(f"no depth model at {path} (config.json missing). {_HOW}")
        try:
            from transformers import AutoImageProcessor, AutoModelForDepthEstimation
        except ImportError as exc:
            raise MissingResourceError(f"the network depth backend needs `transformers` ({exc}). {_HOW}") from None
        self.processor = AutoImageProcessor.from_pretrained(path, local_files_only=True)
        self.model = AutoModelForDepthEstimation.from_pretrained(path, local_files_only=True).eval()

    def predict(self, frames: np.ndarray) -> np.ndarray:
        import torch

        out = []
        with torch.no_grad():
            for f in frames:
                inputs = self.processor(images=f, return_tensors="pt")
                pred = self.model(**inputs).predicted_depth  # relative inverse depth (disparity)
                pred = torch.nn.functional.interpolate(pred[:, None], size=f.shape[:2], mode="bicubic")[0, 0]
                disparity = pred.clamp_min(1e-6).numpy()
                out.append((1.0 / disparity).astype(np.float32))
        return np.stack(out)
