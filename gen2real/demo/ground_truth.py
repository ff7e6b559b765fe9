"""The GroundTruth record of a synthetic demonstration: the clean and rendered hand and object
trajectories, the true cameras and the rendered depth (for evaluation and training only)."""

from __future__ import annotations

from artifacts_schema import GroundTruthRecord
from gen2real.config.schema import VideoConfig


def ground_truth_record(demo, object_id: str, video_id: str, config: VideoConfig) -> GroundTruthRecord:
    """The GroundTruth of ``demo`` (a :class:`~gen2real.demo.synthetic.Demonstration`) for the
    stored video ``video_id``: its world-frame trajectories as they are (the hands' keypoints
    are their motions' own, :func:`~gen2real.trajectory.keypoints_from`)."""
    return GroundTruthRecord.from_trajectories(
        object_id=object_id, video_id=video_id, hand_clean=demo.clean.hand, hand_rendered=demo.rendered.hand,
        object_clean=demo.clean.object, object_rendered=demo.rendered.object, T_world_camera=demo.camera_poses,
        object_scale=demo.object_scale, grasped=demo.clean.grasped, phase=demo.clean.phase, depth=demo.depth,
        strategy=demo.grasp.strategy.as_dict(),
        grasp={"metrics": demo.grasp.metrics, "global_orient": demo.grasp.global_orient,
               "transl": demo.grasp.transl, "pose": demo.grasp.pose},
        shape={"scale": demo.clean.hand.scale, "finger_scale": [1.0] * 5},
        defects=config.defects.model_dump(mode="json"),
    )  # fmt: skip
