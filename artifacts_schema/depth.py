"""DepthVideo (stage 2) record and its MCAP layout: ``/depth/info`` (gen2real.DepthInfo, t=0),
``/camera/calibration`` (t=0) and ``/camera/depth`` (foxglove.RawImage 32FC1 metres, per frame)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from artifacts_schema import foxglove as fx
from artifacts_schema.errors import SchemaError
from artifacts_schema.mcap_io import McapReader, McapWriter
from artifacts_schema.scene import CAMERA, CameraModel, _read_version, _write_provenance

DEPTH_SCHEMA_VERSION = 1


@dataclass(frozen=True)
class DepthVideoRecord:
    """Metric depth (T, H, W) float32 metres for a video, and how it was aligned."""

    video_id: str
    backend: str
    simulated: bool
    fps: float
    depth: np.ndarray
    camera: CameraModel
    alignment: dict[str, Any]

    def __post_init__(self) -> None:
        if self.depth.ndim != 3 or self.depth.dtype != np.float32:
            raise SchemaError(f"depth must be (T, H, W) float32, got {self.depth.shape} {self.depth.dtype}")
        if not np.all(np.isfinite(self.depth)):
            raise SchemaError("depth holds NaN or Inf (mark missing depth as 0)")

    def write_mcap(self, path: Path, provenance: dict[str, Any], config: dict[str, Any]) -> None:
        prov = {**provenance, "artifact_type": "DepthVideo", "schema_version": DEPTH_SCHEMA_VERSION}
        with McapWriter(path) as w:
            _write_provenance(w, prov, config)
            w.add_json("/depth/info", "gen2real.DepthInfo", {
                "schema_version": DEPTH_SCHEMA_VERSION, "video_id": self.video_id, "backend": self.backend,
                "simulated": self.simulated, "fps": self.fps, "frames": len(self.depth),
                "camera": self.camera.as_dict(), "alignment": self.alignment}, 0)  # fmt: skip
            cam = self.camera
            w.add_protobuf("/camera/calibration", fx.camera_calibration(cam.K, cam.width, cam.height, CAMERA, 0), 0)
            for i, d in enumerate(self.depth):
                t = round(i * 1e9 / self.fps)
                w.add_protobuf("/camera/depth", fx.raw_image(d, CAMERA, t, "32FC1"), t)

    @classmethod
    def read_mcap(cls, path: Path) -> DepthVideoRecord:
        with McapReader(path) as r:
            _read_version(r, "DepthVideo")
            info = r.one("/depth/info").value
            depth = np.stack([fx.decode_raw_image(m.value) for m in r.messages(["/camera/depth"])])
        return cls(video_id=info["video_id"], backend=info["backend"], simulated=info["simulated"],
                   fps=float(info["fps"]), depth=depth, camera=CameraModel(**info["camera"]),
                   alignment=info["alignment"])  # fmt: skip
