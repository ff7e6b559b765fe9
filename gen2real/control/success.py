"""The paper's success criteria, and exactly how they are measured here.

At **every control step** of a trial (the demonstration's duration plus ``hold_seconds``,
the rule of the trackers these thresholds come from), in the **world frame**:

* **rotation error**: geodesic angle between the simulated object's rotation and the object
  reference's (the demonstration's object trajectory, moved with the trial's random initial
  pose), < ``rotation_deg`` (30°); for a body of revolution (a can, a bowl: its spin about its
  axis cannot be seen, :mod:`gen2real.objects.symmetry`) the angle minimised over those spins,
  the tilt between the two poses' axes;
* **translation error**: distance between the object's frame origin and the reference's,
  < ``translation_m`` (3 cm);
* **mean per-joint position error**: the mean, over the hand's jointed links, of the distance
  between each link's origin (its joint's position) in simulation and in the anchor posed
  kinematically (the retargeted trajectory at that step, moved with the trial), < 8 cm;
* **mean per-fingertip position error**: the same over the fingertip sites, < 6 cm.

A trial succeeds when all four hold at every step; its reported errors are each criterion's
worst step (and the mean over steps).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gen2real.config.schema import SuccessConfig
from gen2real.control.reward import rotation_angle
from gen2real.objects.symmetry import axis_angle


@dataclass(frozen=True)
class StepErrors:
    rotation_deg: float
    translation_m: float
    joint_position_m: float
    fingertip_position_m: float

    def passes(self, cfg: SuccessConfig) -> dict[str, bool]:
        return {
            "rotation": self.rotation_deg < cfg.rotation_deg,
            "translation": self.translation_m < cfg.translation_m,
            "joint_position": self.joint_position_m < cfg.joint_position_m,
            "fingertip_position": self.fingertip_position_m < cfg.fingertip_position_m,
        }


def step_errors(T_obj, T_obj_ref, links, links_ref, tips, tips_ref, axis=None) -> StepErrors:
    """The four errors of one step; ``axis`` (object frame), a body of revolution's."""
    Ra, Rb = T_obj[:3, :3], T_obj_ref[:3, :3]
    rot = rotation_angle(Ra, Rb) if axis is None else axis_angle(Ra, Rb, np.asarray(axis))
    return StepErrors(
        rotation_deg=float(np.degrees(rot)),
        translation_m=float(np.linalg.norm(T_obj[:3, 3] - T_obj_ref[:3, 3])),
        joint_position_m=float(np.linalg.norm(links - links_ref, axis=-1).mean()),
        fingertip_position_m=float(np.linalg.norm(tips - tips_ref, axis=-1).mean()),
    )
