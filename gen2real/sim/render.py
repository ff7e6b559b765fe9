"""Off-screen RGB and depth rendering of a MuJoCo model from a fixed camera."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from gen2real.config.schema import RenderConfig

# OpenCV optical frame (x right, y down, z forward) → MuJoCo camera (x right, y up, z back).
OPTICAL_TO_MUJOCO = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class Camera:
    name: str
    width: int
    height: int
    zfar: float


class SceneRenderer:
    """Renders ``(H, W, 3)`` uint8 RGB and ``(H, W)`` float32 depth (metres, 0 = nothing).

    Shadows, reflections and the skybox follow :class:`RenderConfig` (off: about 5x faster
    on a CPU). Use as a context manager or call :meth:`close`.
    """

    def __init__(self, model: mujoco.MjModel, camera: Camera, cfg: RenderConfig):
        self.model = model
        self.camera = camera
        self._renderer = mujoco.Renderer(model, height=camera.height, width=camera.width)
        self._flags = {
            mujoco.mjtRndFlag.mjRND_SHADOW: cfg.shadows,
            mujoco.mjtRndFlag.mjRND_REFLECTION: cfg.reflections,
            mujoco.mjtRndFlag.mjRND_SKYBOX: cfg.skybox,
        }
        self._option = mujoco.MjvOption()  # default: collision group 3 hidden

    def _update(self, data: mujoco.MjData) -> None:
        self._renderer.update_scene(data, camera=self.camera.name, scene_option=self._option)
        for flag, on in self._flags.items():
            self._renderer.scene.flags[flag] = on

    def rgb(self, data: mujoco.MjData) -> np.ndarray:
        self._renderer.disable_depth_rendering()
        self._update(data)
        return self._renderer.render().copy()

    def depth(self, data: mujoco.MjData) -> np.ndarray:
        """Depth along the optical axis; pixels at or beyond the far plane are 0."""
        self._renderer.enable_depth_rendering()
        self._update(data)
        d = self._renderer.render().astype(np.float32)
        self._renderer.disable_depth_rendering()
        d[~np.isfinite(d) | (d >= self.camera.zfar * 0.999)] = 0.0
        return d

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
