"""Kinematic retargeting of a human hand trajectory to a robot hand."""

#: bump when retargeting's algorithm changes, so cached RobotTrajectory artifacts are recomputed
RETARGET_STAGE_VERSION = "1"
