"""Kinematic retargeting of a human hand trajectory to a robot hand."""
