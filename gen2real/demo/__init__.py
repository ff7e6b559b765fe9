"""Demonstration generation: language → grasp strategy → human grasp → synthetic video."""

#: bump when the demonstrator's algorithm changes, so cached videos are recomputed
VIDEO_STAGE_VERSION = "3"
