"""Gen2Real: dexterous grasping learned from one generated hand-object video.

The domain library. Plain Python (numpy, torch, mujoco, open3d, trimesh): nothing in
this package imports Prefect; orchestration lives in ``tasks/`` and ``flows/``.
"""

import os as _os

# MuJoCo chooses its GL backend when first imported: off-screen EGL unless the user chose.
_os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
