"""Stages 3 (parse) and 4 (align): the hand and the object recovered from the video and its
depth, then put in the Scene's world frame.

* :mod:`~gen2real.perception.segment`: hand / object / background masks per frame.
* :mod:`~gen2real.perception.object_track`: mesh registration (FPFH + RANSAC, ICP) and tracking.
* :mod:`~gen2real.perception.hand_fit`: the hand model fitted to the hand's depth cloud.
* :mod:`~gen2real.perception.adapters`: HaMeR and FoundationPose behind the same interfaces.
* :mod:`~gen2real.perception.camera_motion`: KISS-ICP on the static background.
* :mod:`~gen2real.perception.align`: hand ICP refinement, world frame.
* :mod:`~gen2real.perception.quality`: MPJPE, ADD-S, FD, jerk against GroundTruth (evaluation only).
"""

# parse 4: the hand fit keeps its skin out of the tracked object; 5: the refined table plane; 6: the keypoints
# are the fitted motion's own, in float64 (gen2real.trajectory.keypoints_from)
PARSE_STAGE_VERSION = "7"  # 7: an occluded object frame (min_visible) is invalid
#: 3: the ICP correction and the world frame applied by HandTrajectory.transformed; 4: unseen object
#: frames held, or carried by the gripping hand
ALIGN_STAGE_VERSION = "4"
QUALITY_STAGE_VERSION = "3"  # 2: the camera's error; 3: the object's path is its centroid's
