"""Robot hands: the project's Inspire RH56 model (MJCF) and its kinematic facts."""

from pathlib import Path

ASSETS = Path(__file__).parent / "assets"
INSPIRE_RIGHT_MJCF = ASSETS / "inspire_right.xml"

#: actuated joint → [(coupled joint, multiplier, offset)]: coupled = multiplier * actuated + offset
INSPIRE_COUPLINGS: dict[str, list[tuple[str, float, float]]] = {
    "thumb_proximal_pitch_joint": [("thumb_intermediate_joint", 1.334, 0.0), ("thumb_distal_joint", 0.667, 0.0)],
    **{
        f"{f}_proximal_joint": [(f"{f}_intermediate_joint", 1.06399, -0.04545)]
        for f in ("index", "middle", "ring", "pinky")
    },
}
INSPIRE_ACTUATED = ("thumb_proximal_yaw_joint", "thumb_proximal_pitch_joint", "index_proximal_joint",
                    "middle_proximal_joint", "ring_proximal_joint", "pinky_proximal_joint")  # fmt: skip
INSPIRE_TIPS = ("thumb_tip", "index_tip", "middle_tip", "ring_tip", "pinky_tip")


def coupled_joints(actuated: dict[str, float]) -> dict[str, float]:
    """All 12 joint values from the 6 actuated ones, by the hand's linear couplings."""
    out = dict(actuated)
    for joint, followers in INSPIRE_COUPLINGS.items():
        for follower, k, b in followers:
            out[follower] = k * actuated[joint] + b
    return out
