"""What an arm and a hand backend do: the sim twin (:mod:`gen2real.rollout.twin`) and the real
drivers (:mod:`gen2real.rollout.ur`, :mod:`gen2real.rollout.inspire`) implement the same two
protocols, and the safety layer (:mod:`gen2real.rollout.safety`) is the only caller of either.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

#: the Inspire RH56's degrees of freedom, in its register order
HAND_DOFS = ("little", "ring", "middle", "index", "thumb_bend", "thumb_rotation")


@dataclass(frozen=True)
class ArmState:
    """One reading of the arm: joints (rad, rad/s), the TCP pose in the base frame (4 x 4; ``None``
    where the backend does not measure it, the twin's every-cycle reading) and the controller's
    safety flags."""

    q: np.ndarray
    qd: np.ndarray
    T_base_tcp: np.ndarray | None
    protective_stop: bool = False
    emergency_stop: bool = False
    safety_mode: int = 1  # UR: 1 normal, 3 protective stop, 7 robot emergency stop, ...
    timestamp: float = 0.0


@dataclass(frozen=True)
class HandState:
    """One reading of the hand's registers (6 values each, register order)."""

    angle: np.ndarray  # ANGLE_ACT, 0-1000
    force: np.ndarray  # FORCE_ACT, 0-1000 units
    error: np.ndarray = field(default_factory=lambda: np.zeros(6, dtype=int))  # ERROR, one byte per dof
    status: np.ndarray = field(default_factory=lambda: np.zeros(6, dtype=int))
    temperature: np.ndarray = field(default_factory=lambda: np.zeros(6, dtype=int))


@runtime_checkable
class ArmBackend(Protocol):
    """A UR arm: joint servoing at its servo rate, stops, and its state."""

    name: str
    address: str

    def state(self) -> ArmState: ...

    def servo_j(self, q: np.ndarray) -> None:
        """Servo the joints toward ``q`` (rad) over one servo period."""

    def move_j(self, q: np.ndarray, speed: float) -> None:
        """Move to ``q`` at ``speed`` rad/s and come to rest there (the start of a rollout)."""

    def servo_stop(self) -> None:
        """End servoing and decelerate to rest (ur-rtde's ``servoStop``)."""

    def stop_l(self) -> None:
        """Decelerate the TCP to rest (ur-rtde's ``stopL``)."""

    def close(self) -> None: ...


@runtime_checkable
class HandBackend(Protocol):
    """An Inspire-style hand: six angle, force and speed setpoints, and its registers read back."""

    name: str
    address: str

    def set_angles(self, angles: np.ndarray) -> None:
        """ANGLE_SET: 6 values in 0-1000 (register order)."""

    def set_forces(self, forces: np.ndarray) -> None:
        """FORCE_SET: 6 values in 0-1000."""

    def set_speeds(self, speeds: np.ndarray) -> None:
        """SPEED_SET: 6 values in 0-1000."""

    def read(self) -> HandState: ...

    def close(self) -> None: ...
