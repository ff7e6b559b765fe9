"""The GroundTruth record of a synthetic demonstration: the clean and rendered hand and object
trajectories, the true cameras and the rendered depth (for evaluation and training only)."""

from __future__ import annotations

import numpy as np

from artifacts_schema import GroundTruthRecord, HandTrack
from gen2real.config.schema import VideoConfig


def _track(model, motion) -> HandTrack:
    """A demonstrator motion as a HandTrack with its 21 keypoints (metres, world)."""
    import torch

    with torch.no_grad():
        to = lambda x: torch.as_tensor(np.asarray(x), dtype=torch.float64)  # noqa: E731
        keypoints = model(to(motion.global_orient), to(motion.pose), to(motion.transl), with_points=False).keypoints
    return HandTrack(motion.global_orient, motion.transl, motion.pose, keypoints.numpy())


def ground_truth_record(demo, object_id: str, video_id: str, config: VideoConfig) -> GroundTruthRecord:
    """The GroundTruth of ``demo`` (a :class:`~gen2real.demo.synthetic.Demonstration`) for the
    stored video ``video_id``."""
    import torch

    from gen2real.hand import HandModel

    hand = HandModel(n_points=config.hand_points, dtype=torch.float64)
    return GroundTruthRecord(
        object_id=object_id, video_id=video_id, fps=config.fps, times=demo.clean.times,
        hand_clean=_track(hand, demo.clean), hand_rendered=_track(hand, demo.rendered),
        T_world_object_clean=demo.clean.T_world_object, T_world_object_rendered=demo.rendered.T_world_object,
        T_world_camera=demo.camera_poses, object_scale=demo.object_scale, grasped=demo.clean.grasped,
        phase=demo.clean.phase, depth=demo.depth, strategy=demo.grasp.strategy.as_dict(),
        grasp={"metrics": demo.grasp.metrics, "global_orient": demo.grasp.global_orient,
               "transl": demo.grasp.transl, "pose": demo.grasp.pose},
        shape={"scale": 1.0, "finger_scale": [1.0] * 5},
        defects=config.defects.model_dump(mode="json"),
    )  # fmt: skip
