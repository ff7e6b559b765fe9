"""``network``: a monocular depth network from a local weights folder (Depth Anything through
``transformers``), predicting relative depth that :mod:`gen2real.depth.align` makes metric.

Nothing is downloaded: the folder must hold the model (``config.json``, weights and the image
processor's ``preprocessor_config.json``), e.g. a saved ``depth-anything/Depth-Anything-V2-Small-hf``.

What a model predicts depends on its head. Depth Anything's ``relative`` head (and DPT / MiDaS)
predicts affine-invariant inverse depth (disparity: large is near), which is inverted here; its
``metric`` head (e.g. ``Depth-Anything-V2-Metric-Indoor-Small-hf``), ZoeDepth, GLPN and Depth Pro
predict depth in metres, which is passed through. Inverting a disparity whose shift is unknown
gives depth up to a scale only where that shift is small; :func:`gen2real.depth.align.align_depth`
then fits an affine map in depth, which absorbs the scale but not a large disparity shift.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np

from gen2real.errors import Gen2RealError, MissingResourceError

_HOW = ("Save a Depth Anything model with transformers' save_pretrained() to a folder, "
        "`pip install 'gen2real[network]'`, and set depth.weights_path to that folder.")  # fmt: skip

#: what the model types without a ``depth_estimation_type`` predict
_OUTPUT_BY_MODEL_TYPE: dict[str, Literal["disparity", "depth"]] = {
    "dpt": "disparity",  # DPT / MiDaS: relative inverse depth
    "glpn": "depth",
    "zoedepth": "depth",
    "depth_pro": "depth",
    "prompt_depth_anything": "depth",
}
#: a disparity below this fraction of the video's largest one counts as this far (the sky, or no
#: prediction: Depth Anything's ReLU head outputs 0 there), so its inverse stays finite
_MIN_DISPARITY_FRACTION = 1e-2


class DepthNetworkError(Gen2RealError, RuntimeError):
    """The network's prediction cannot be used (no positive value in a whole video)."""


def output_kind(model_config) -> Literal["disparity", "depth"]:
    """Whether a ``transformers`` depth model predicts ``"disparity"`` (inverse depth) or ``"depth"``.

    Depth Anything says so in ``depth_estimation_type`` (``relative``: disparity, ``metric``:
    metres); other model types are known by ``model_type``.

    Raises:
        MissingResourceError: a model type this backend does not know.
    """
    kind = getattr(model_config, "depth_estimation_type", None)
    if kind == "metric":
        return "depth"
    if kind == "relative":
        return "disparity"
    model_type = getattr(model_config, "model_type", None)
    if model_type in _OUTPUT_BY_MODEL_TYPE:
        return _OUTPUT_BY_MODEL_TYPE[model_type]
    raise MissingResourceError(
        f"the depth model's type {model_type!r} is not one whose output (depth or disparity) this backend knows; "
        f"known: depth_anything, {', '.join(sorted(_OUTPUT_BY_MODEL_TYPE))}. {_HOW}"
    )


def disparity_to_depth(disparity: np.ndarray) -> np.ndarray:
    """Relative depth (T, H, W) float32 from relative disparity (T, H, W): ``1 / disparity``.

    A disparity below 1 % of the video's largest (one threshold for the whole video, so frames stay
    consistent) is taken as that 1 %: such pixels are far, 100 times the nearest, not infinitely.

    Raises:
        DepthNetworkError: no disparity in the video is positive (the network predicted nothing).
    """
    top = float(np.max(disparity)) if disparity.size else 0.0
    if not np.isfinite(top) or top <= 0:
        raise DepthNetworkError(f"the depth network predicted no positive disparity in {len(disparity)} frames "
                                f"(largest {top}); are these the right weights for this model?")  # fmt: skip
    if not np.all(np.isfinite(disparity)):
        raise DepthNetworkError("the depth network predicted NaN or Inf")
    return (1.0 / np.maximum(disparity, _MIN_DISPARITY_FRACTION * top)).astype(np.float32)


def as_uint8_frames(frames: np.ndarray) -> np.ndarray:
    """RGB frames as (T, H, W, 3) uint8; float frames in [0, 1] are scaled to [0, 255].

    Raises:
        ValueError: another shape, or float values outside [0, 1].
    """
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or len(frames) == 0:
        raise ValueError(f"frames must be RGB (T, H, W, 3) with T >= 1, got shape {frames.shape}")
    if frames.dtype == np.uint8:
        return frames
    if np.issubdtype(frames.dtype, np.floating) and np.nanmin(frames) >= 0.0 and np.nanmax(frames) <= 1.0:
        return np.rint(frames * 255.0).astype(np.uint8)
    raise ValueError(f"frames must be uint8 in [0, 255] or float in [0, 1], got {frames.dtype} "
                     f"in [{np.nanmin(frames)}, {np.nanmax(frames)}]")  # fmt: skip


class DepthNetwork:
    """Relative depth (T, H, W) for RGB frames (T, H, W, 3) from a local ``transformers`` model.

    Args:
        weights_path: a folder holding the model and its image processor (``save_pretrained``).
        batch_size: frames per forward pass (memory grows with it; the result does not change).

    Attributes:
        kind: what the model predicts, ``"disparity"`` (inverted by :meth:`predict`) or ``"depth"``.
    """

    def __init__(self, weights_path: str | None, batch_size: int = 8):
        if not weights_path:
            raise MissingResourceError(f"depth.backend=network needs depth.weights_path. {_HOW}")
        if batch_size < 1:
            raise ValueError(f"batch_size must be at least 1, got {batch_size}")
        path = Path(weights_path).expanduser()
        if not (path / "config.json").is_file():
            raise MissingResourceError(f"no depth model at {path} (config.json missing). {_HOW}")
        try:
            import torch
            from transformers import AutoImageProcessor, AutoModelForDepthEstimation
        except ImportError as exc:
            raise MissingResourceError(f"the network depth backend needs `transformers` ({exc}). {_HOW}") from None
        try:
            self.processor = AutoImageProcessor.from_pretrained(path, local_files_only=True)
        except OSError as exc:
            raise MissingResourceError(f"no image processor at {path} ({exc}). {_HOW}") from None
        # float32 whatever the checkpoint's dtype: half precision is slow or unsupported on a CPU
        self.model = AutoModelForDepthEstimation.from_pretrained(path, local_files_only=True, dtype=torch.float32)
        self.model.eval()
        self.kind = output_kind(self.model.config)
        self.batch_size = batch_size

    def predict_raw(self, frames: np.ndarray) -> np.ndarray:
        """The model's own output (T, H, W) float32 at the frames' size: disparity or depth (:attr:`kind`).

        Frames go through the image processor (resize to the model's input size, normalise) in
        batches of ``batch_size``; each prediction is resized back to (H, W) bilinearly (bicubic
        overshoots below zero at depth edges).
        """
        import torch

        frames = as_uint8_frames(frames)
        h, w = frames.shape[1:3]
        out = []
        with torch.inference_mode():
            for start in range(0, len(frames), self.batch_size):
                batch = list(frames[start : start + self.batch_size])
                inputs = self.processor(images=batch, return_tensors="pt")
                pred = self.model(**inputs).predicted_depth  # (B, h', w')
                pred = torch.nn.functional.interpolate(pred[:, None].float(), size=(h, w), mode="bilinear",
                                                       align_corners=False)[:, 0]  # fmt: skip
                out.append(pred.numpy())
        return np.concatenate(out).astype(np.float32)

    def predict(self, frames: np.ndarray) -> np.ndarray:
        """Relative depth (T, H, W) float32, positive and finite, for RGB frames (T, H, W, 3).

        Affine-related to metric depth (for a disparity model, only approximately: see the module
        docstring); :func:`gen2real.depth.align.align_depth` makes it metric.
        """
        raw = self.predict_raw(frames)
        if self.kind == "disparity":
            return disparity_to_depth(raw)
        if not np.all(np.isfinite(raw)) or not (raw > 0).any():
            raise DepthNetworkError("the depth network predicted no positive finite depth")
        return raw
