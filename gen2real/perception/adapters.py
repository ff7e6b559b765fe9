"""Adapters for the networks the paper parses with, behind the default backends' interfaces.

* :class:`HamerAdapter`: HaMeR (Pavlakos et al., CVPR 2024) hand mesh recovery. Per frame it
  sends the image and the hand's box and reads HaMeR's documented outputs:
  ``pred_keypoints_3d`` (21 × 3, OpenPose order, metres, relative to the camera translation),
  ``pred_cam_t_full`` (3, the translation in the full image's camera, computed with
  ``focal_length``) and ``pred_mano_params`` (``global_orient`` 1 × 3 × 3, ``hand_pose``
  15 × 3 × 3, ``betas`` 10). The keypoints, rescaled to this camera's focal length, are what
  this project uses: its own hand model is fitted to them (MANO's rotation conventions differ
  from this model's), giving a :class:`~gen2real.perception.hand_fit.HandFit` in camera frame
  (its trajectory's keypoints are the fitted model's).
* :class:`FoundationPoseAdapter`: FoundationPose (Wen et al., CVPR 2024) 6-D object tracking,
  whose documented output is ``ob_in_cam``, the 4 × 4 object pose in the camera, from
  ``register(K, rgb, depth, ob_mask)`` on the first frame and ``track_one(rgb, depth, K)`` after.
  Validity uses the default tracker's fitness and free-space tests on the segmented cloud.

Either runs against a local HTTP service (``service_url``: ``POST /predict`` for HaMeR,
``POST /register`` and ``POST /track`` for FoundationPose, JSON in and out, images as base64
PNG, depth as base64 float32) or from a local checkout with weights (``weights_path``); with
neither, or with the package or weights missing, it fails at once saying what to supply.
"""

from __future__ import annotations

import base64
import io
import json
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import torch

from gen2real.config.schema import AdapterConfig, ObjectParseConfig
from gen2real.errors import MissingResourceError
from gen2real.hand import HandModel, JointLimits, openpose_to_mano
from gen2real.perception.hand_fit import HandFit
from gen2real.perception.object_track import ObjectTrack, ObjectTracker
from gen2real.trajectory import HandTrajectory, ObjectTrajectory, keypoints_from


def _png(image: np.ndarray) -> str:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG")
    return base64.b64encode(buf.getvalue()).decode()


def _post(url: str, payload: dict, timeout: float) -> dict:
    req = urllib.request.Request(url, data=json.dumps(payload).encode(), headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as resp:
            return json.loads(resp.read())
    except (urllib.error.URLError, TimeoutError, ConnectionError) as exc:
        raise MissingResourceError(f"the service at {url} did not answer ({exc}); is it running?") from exc


def _needs(name: str, cfg: AdapterConfig, key: str, how: str) -> None:
    if cfg.service_url is None and cfg.weights_path is None:
        raise MissingResourceError(
            f"parse backend {name} needs {key}.service_url (a local {name} service) or {key}.weights_path "
            f"({how}); neither is set. The offline default needs neither: set the backend back to its default."
        )
    if cfg.service_url is None and not Path(cfg.weights_path).exists():
        raise MissingResourceError(f"{key}.weights_path={cfg.weights_path!r} does not exist ({how})")


def _box(mask: np.ndarray, pad: float = 0.2) -> list[float]:
    v, u = np.nonzero(mask)
    x0, x1, y0, y1 = u.min(), u.max(), v.min(), v.max()
    w, h = x1 - x0, y1 - y0
    return [float(x0 - pad * w), float(y0 - pad * h), float(x1 + pad * w), float(y1 + pad * h)]


def fit_to_keypoints(keypoints: np.ndarray, valid: np.ndarray, iterations: int = 300, seed: int = 0):
    """This project's hand model fitted to 21 MANO-order keypoints per frame (camera frame):
    ``(global_orient, transl, pose, fitted keypoints, residual per frame)``, all frames batched."""
    torch.manual_seed(seed)
    kp = torch.as_tensor(keypoints, dtype=torch.float32)
    n = len(kp)
    model, limits = HandModel(n_points=50), JointLimits()
    # wrist frame from the keypoints (MANO order): x toward the middle MCP, z out of the back of the hand
    wrist, mid, idx, lit = kp[:, 0], kp[:, 4], kp[:, 1], kp[:, 7]
    x = torch.nn.functional.normalize(mid - wrist, dim=-1)
    z = torch.cross(lit - wrist, idx - wrist, dim=-1)
    z = torch.nn.functional.normalize(z - (z * x).sum(-1, keepdim=True) * x, dim=-1)
    y = torch.cross(z, x, dim=-1)
    import roma

    orient = roma.rotmat_to_rotvec(torch.stack([x, y, z], -1)).clone()
    transl = wrist.clone()
    local = limits.to_local(limits.flexion_pose(0.2, (n,))).clone()
    params = [orient, transl, local]
    for p in params:
        p.requires_grad_(True)
    opt = torch.optim.Adam(params, lr=0.02)
    for _ in range(iterations):
        opt.zero_grad()
        out = model(orient, limits.from_local(local), transl, with_points=False)
        loss = (out.keypoints - kp).pow(2).sum(-1).mean(-1) + 1e-4 * (
            limits.violation(limits.from_local(local)) ** 2
        ).sum((-1, -2))
        loss.sum().backward()
        opt.step()
    with torch.no_grad():
        pose = limits.clamp(limits.from_local(local)).numpy().astype(np.float64)
    orient, transl = orient.detach().numpy().astype(np.float64), transl.detach().numpy().astype(np.float64)
    fitted = keypoints_from(orient, transl, pose)
    residual = np.linalg.norm(fitted - np.asarray(keypoints, dtype=np.float64), axis=-1).mean(-1)
    return orient, transl, pose, fitted, residual


def hamer_keypoints(response: dict, fx: float) -> np.ndarray:
    """Camera-frame MANO-order keypoints (21, 3) from one HaMeR response (batch of one)."""
    kp = np.asarray(response["pred_keypoints_3d"], dtype=np.float64).reshape(-1, 21, 3)[0]
    cam_t = np.asarray(response["pred_cam_t_full"], dtype=np.float64).reshape(-1, 3)[0]
    focal = float(response.get("focal_length", fx))
    pts = kp + cam_t
    pts *= np.array([1.0, 1.0, fx / focal])[None]  # HaMeR's depth for its focal length, rescaled to ours
    if not np.all(np.isfinite(pts)):
        raise ValueError("HaMeR returned non-finite keypoints")
    return openpose_to_mano(pts)


class HamerAdapter:
    """HaMeR behind the hand parser's interface (see the module docstring)."""

    def __init__(self, cfg: AdapterConfig):
        _needs(
            "hamer",
            cfg,
            "parse.hand.hamer",
            "a HaMeR checkout with _DATA/hamer_ckpts and its `hamer` package installed",
        )
        self.cfg = cfg

    def _predict_service(self, image: np.ndarray, box: list[float], fx: float) -> dict:
        return _post(self.cfg.service_url.rstrip("/") + "/predict",
                     {"image": _png(image), "bbox": box, "right": True, "focal_length": fx}, self.cfg.timeout)  # fmt: skip  # noqa: E501

    def _predict_local(
        self, image: np.ndarray, box: list[float], fx: float
    ) -> dict:  # pragma: no cover - needs CUDA + weights
        try:
            from hamer.datasets.vitdet_dataset import ViTDetDataset
            from hamer.models import load_hamer
            from hamer.utils.renderer import cam_crop_to_full
        except ImportError as exc:
            raise MissingResourceError(
                f"the `hamer` package is not installed ({exc}); install HaMeR from its repository"
            ) from exc
        if not hasattr(self, "_model"):
            ckpt = Path(self.cfg.weights_path) / "_DATA" / "hamer_ckpts" / "checkpoints" / "hamer.ckpt"
            if not ckpt.exists():
                raise MissingResourceError(f"HaMeR checkpoint {ckpt} is missing (run HaMeR's fetch_demo_data.sh)")
            self._model, self._model_cfg = load_hamer(str(ckpt))
            self._model.eval()
        ds = ViTDetDataset(
            self._model_cfg, image[..., ::-1].copy(), np.asarray([box]), np.asarray([1.0]), rescale_factor=2.0
        )
        batch = {k: (v[None] if isinstance(v, np.ndarray) else v) for k, v in ds[0].items()}
        batch = {k: torch.as_tensor(v) for k, v in batch.items()}
        with torch.no_grad():
            out = self._model(batch)
        img_size = batch["img_size"].float()
        focal = self._model_cfg.EXTRA.FOCAL_LENGTH / self._model_cfg.MODEL.IMAGE_SIZE * img_size.max()
        cam_t = cam_crop_to_full(
            out["pred_cam"], batch["box_center"].float(), batch["box_size"].float(), img_size, focal
        )
        return {"pred_keypoints_3d": out["pred_keypoints_3d"].numpy().tolist(), "pred_cam_t_full": cam_t.numpy().tolist(),  # noqa: E501
                "focal_length": float(focal)}  # fmt: skip

    def parse(self, rgb, depth, K, hand_masks, *, fps: float, progress=None, min_pixels: int = 30) -> HandFit:
        """The hand of ``rgb`` (T, H, W, 3) at ``fps``: HaMeR's keypoints in each frame with
        ``min_pixels`` hand pixels, this project's hand model fitted to them (camera frame)."""
        t0 = time.perf_counter()
        n = len(rgb)
        kps = np.zeros((n, 21, 3))
        seen = np.zeros(n, bool)
        for i in range(n):
            if hand_masks[i].sum() >= min_pixels:
                box = _box(hand_masks[i])
                predict = self._predict_service if self.cfg.service_url else self._predict_local
                kps[i] = hamer_keypoints(predict(rgb[i], box, float(K[0][0])), float(K[0][0]))
                seen[i] = True
            if progress is not None:
                progress(0.7 * (i + 1) / n)
        if not seen.any():  # no frame shows the hand: a rest pose, invalid in every frame (the report says so)
            hand = HandTrajectory.from_motion(np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 45)), fps=fps,
                                              frame="camera", valid=seen)  # fmt: skip
            return HandFit(hand, np.full(n, np.inf), [np.zeros((0, 3))] * n, ["no_hand"] * n, time.perf_counter() - t0)
        first = int(np.argmax(seen))
        filled = kps.copy()
        for i in range(n):  # unseen frames hold the last seen keypoints (flagged invalid)
            if not seen[i]:
                filled[i] = filled[i - 1] if i > first else kps[first]
        orient, transl, pose, fitted, residual = fit_to_keypoints(filled, seen)
        valid = seen & (residual < 0.02)
        conf = np.where(valid, np.exp(-residual / 0.005), 0.0)
        if progress is not None:
            progress(1.0)
        hand = HandTrajectory(orient, transl, pose, fitted, fps, "camera", valid, conf)
        return HandFit(hand, np.where(seen, residual, np.inf), [np.zeros((0, 3))] * n,
                       ["hamer" if s else "no_hand" for s in seen], time.perf_counter() - t0)  # fmt: skip


class FoundationPoseAdapter:
    """FoundationPose behind the object tracker's interface (see the module docstring)."""

    def __init__(self, cfg: AdapterConfig, object_cfg: ObjectParseConfig | None = None):
        _needs("foundationpose", cfg, "parse.object.foundationpose",
               "a FoundationPose checkout with its weights/ folder, and a CUDA GPU")  # fmt: skip
        self.cfg = cfg
        self.object_cfg = object_cfg or ObjectParseConfig()

    def _call(self, endpoint: str, payload: dict) -> np.ndarray:
        if self.cfg.service_url is None:  # pragma: no cover - needs CUDA + weights
            raise MissingResourceError(
                "FoundationPose runs only on CUDA through its own nvdiffrast build; run it as a service (see "
                "parse.object.foundationpose.service_url) from the checkout at " + str(self.cfg.weights_path)
            )
        out = _post(self.cfg.service_url.rstrip("/") + endpoint, payload, self.cfg.timeout)
        T = np.asarray(out["pose"], dtype=np.float64).reshape(4, 4)
        if not np.all(np.isfinite(T)) or not np.allclose(T[3], [0, 0, 0, 1]):
            raise ValueError(f"FoundationPose returned an invalid pose {out['pose']}")
        return T

    def track(self, rgb, depth, K, mesh, *, fps: float, progress=None, seed: int = 0) -> ObjectTrack:
        """The object (``mesh`` ``(vertices, faces)``) through ``rgb`` (T, H, W, 3) at ``fps`` and
        metric ``depth`` (T, H, W), by FoundationPose (camera frame)."""
        import trimesh

        t0 = time.perf_counter()
        s = self.object_cfg
        tracker = ObjectTracker(*mesh, K, s, seed)  # for segmentation and the validity tests
        n = len(rgb)
        stl = io.BytesIO()
        trimesh.Trimesh(*mesh, process=False).export(stl, file_type="stl")
        T = np.repeat(np.eye(4)[None], n, 0)
        valid, fit, free = np.zeros(n, bool), np.zeros(n), np.ones(n)
        method, clouds, masks_out = [], [], []
        registered = False
        for i in range(n):
            prior = tracker.silhouette(T[i - 1], depth[i].shape) if registered else None
            masks, obs = tracker.observe(rgb[i], depth[i], prior, T[i - 1] if registered else None, None, seed + i)
            if not registered and masks.candidates:
                masks, obs, _ = tracker.choose(masks, depth[i], seed + i)
            masks_out.append(masks)
            clouds.append(obs)
            frame = {"rgb": _png(rgb[i]), "depth": base64.b64encode(depth[i].astype("<f4").tobytes()).decode(),
                     "shape": list(depth[i].shape), "K": np.asarray(K).tolist()}  # fmt: skip
            if not registered:
                if len(obs) < s.min_points:
                    method.append("too_few_points")
                    continue
                T[i] = self._call("/register", {**frame, "mask": _png(masks.object.astype(np.uint8) * 255),
                                                "mesh_stl": base64.b64encode(stl.getvalue()).decode()})  # fmt: skip
                registered, method_i = True, "register"
            else:
                T[i], method_i = self._call("/track", frame), "track"
            if len(obs) >= s.min_points:
                fit[i] = tracker.fitness(obs, T[i])[0]
                free[i] = tracker.free_space(depth[i], T[i])
                valid[i] = fit[i] >= s.min_fitness and free[i] < 0.5
            method.append(method_i)
            if progress is not None:
                progress((i + 1) / n)
        if not valid.any():
            from gen2real.perception.object_track import ObjectNotFoundError

            raise ObjectNotFoundError(f"FoundationPose never found the object in the {n} frames")
        first = int(np.argmax(valid))
        T[:first] = T[first]
        track = ObjectTrajectory(T, fps, "camera", valid, fit)
        return ObjectTrack(track, np.full(n, np.nan), free, method, clouds, masks_out, time.perf_counter() - t0)
