"""Demonstration generation: language → grasp strategy → human grasp → synthetic video."""
