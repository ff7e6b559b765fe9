"""The human hand: a MANO-topology model of the project's own, torch-batched and differentiable.

See :mod:`gen2real.hand.topology` for joint and keypoint orders, :mod:`gen2real.hand.model`
for the kinematics and skin, :mod:`gen2real.hand.limits` for joint limits.
"""

from gen2real.hand.topology import (
    FINGERS,
    JOINT_NAMES,
    KEYPOINT_NAMES,
    MANO_TO_OPENPOSE,
    OPENPOSE_TO_MANO,
    PARENTS,
    TIP_INDICES,
    mano_to_openpose,
    openpose_to_mano,
)

#: what loads torch, imported on first use: the topology alone (a robot config, a run's up-front
#: check) must not pay for torch
_LAZY = {"HandModel": "model", "HandOutput": "model", "HandShape": "model", "JointLimits": "limits"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f"gen2real.hand.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'gen2real.hand' has no attribute {name!r}")


__all__ = [
    "FINGERS",
    "JOINT_NAMES",
    "KEYPOINT_NAMES",
    "MANO_TO_OPENPOSE",
    "OPENPOSE_TO_MANO",
    "PARENTS",
    "TIP_INDICES",
    "HandModel",
    "HandOutput",
    "HandShape",
    "JointLimits",
    "mano_to_openpose",
    "openpose_to_mano",
]
