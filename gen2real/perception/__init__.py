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

PARSE_STAGE_VERSION = "5"  # 4: the hand fit keeps its skin out of the tracked object; 5: the refined table plane
ALIGN_STAGE_VERSION = "2"
QUALITY_STAGE_VERSION = "3"  # 2: the camera's error; 3: the object's path is its centroid's
