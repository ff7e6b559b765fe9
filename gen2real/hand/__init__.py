"""The human hand: a MANO-topology model of the project's own, torch-batched and differentiable.

See :mod:`gen2real.hand.topology` for joint and keypoint orders, :mod:`gen2real.hand.model`
for the kinematics and skin, :mod:`gen2real.hand.limits` for joint limits.
"""

from gen2real.hand.limits import JointLimits
from gen2real.hand.model import HandModel, HandOutput, HandShape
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
