"""MuJoCo models and off-screen rendering.

MuJoCo picks its GL backend at import time: off-screen EGL unless the user chose another.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from gen2real.sim.render import Camera, SceneRenderer
from gen2real.sim.scene_model import ObjectBody, build_table_scene

__all__ = ["Camera", "ObjectBody", "SceneRenderer", "build_table_scene"]
