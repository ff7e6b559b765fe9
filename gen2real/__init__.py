"""Gen2Real: dexterous grasping learned from one generated hand-object video.

The domain library. Plain Python (numpy, torch, mujoco, open3d, trimesh): nothing in
this package imports Prefect; orchestration lives in ``tasks/`` and ``flows/``.
"""

__version__ = "0.1.0"
