"""MANO's joint topology and the two keypoint orders in use.

Joints (16, MANO order): 0 wrist; 1-3 index (MCP, PIP, DIP); 4-6 middle; 7-9 little;
10-12 ring; 13-15 thumb (CMC, MCP, IP). The 45-D pose holds one axis-angle (3) per joint
1..15, each relative to its parent, in the rest-pose frame (MANO's convention).

Keypoints (21): **MANO order** is the 16 joints then the tips thumb, index, middle, ring,
little (16-20). Every gen2real artifact stores MANO order. **OpenPose order** (what HaMeR
outputs): 0 wrist, 1-4 thumb (CMC, MCP, IP, tip), 5-8 index, 9-12 middle, 13-16 ring,
17-20 little (each root to tip).
"""

from __future__ import annotations

import numpy as np

JOINT_NAMES: tuple[str, ...] = (
    "wrist",
    "index_mcp", "index_pip", "index_dip",
    "middle_mcp", "middle_pip", "middle_dip",
    "little_mcp", "little_pip", "little_dip",
    "ring_mcp", "ring_pip", "ring_dip",
    "thumb_cmc", "thumb_mcp", "thumb_ip",
)  # fmt: skip
PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14)
TIP_NAMES: tuple[str, ...] = ("thumb_tip", "index_tip", "middle_tip", "ring_tip", "little_tip")
KEYPOINT_NAMES: tuple[str, ...] = JOINT_NAMES + TIP_NAMES
#: fingertip keypoint index → the joint whose frame carries it
TIP_PARENTS: tuple[int, ...] = (15, 3, 6, 12, 9)
TIP_INDICES: tuple[int, ...] = (16, 17, 18, 19, 20)

#: finger name → its joint indices root to tip, and its tip keypoint index
FINGERS: dict[str, tuple[tuple[int, ...], int]] = {
    "thumb": ((13, 14, 15), 16),
    "index": ((1, 2, 3), 17),
    "middle": ((4, 5, 6), 18),
    "ring": ((10, 11, 12), 19),
    "little": ((7, 8, 9), 20),
}
FINGER_ORDER: tuple[str, ...] = ("thumb", "index", "middle", "ring", "little")

#: OPENPOSE_TO_MANO[i] = MANO keypoint index of OpenPose keypoint i
OPENPOSE_TO_MANO: tuple[int, ...] = (0, 13, 14, 15, 16, 1, 2, 3, 17, 4, 5, 6, 18, 10, 11, 12, 19, 7, 8, 9, 20)
#: MANO_TO_OPENPOSE[j] = OpenPose keypoint index of MANO keypoint j
MANO_TO_OPENPOSE: tuple[int, ...] = tuple(int(i) for i in np.argsort(OPENPOSE_TO_MANO))


def mano_to_openpose(keypoints):
    """Reorder ``(..., 21, D)`` keypoints from MANO order to OpenPose order (numpy or torch)."""
    return keypoints[..., list(OPENPOSE_TO_MANO), :]


def openpose_to_mano(keypoints):
    """Reorder ``(..., 21, D)`` keypoints from OpenPose order to MANO order (numpy or torch)."""
    return keypoints[..., list(MANO_TO_OPENPOSE), :]
