"""Demonstration generation: language → grasp strategy → human grasp → synthetic video."""

VIDEO_STAGE_VERSION = "1"
