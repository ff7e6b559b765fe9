"""Fixtures of the rollout tests: recording backends, and a sim twin of the synthetic box task."""

from __future__ import annotations

import numpy as np
import pytest

from gen2real.config import load_config
from gen2real.robot import ur5e
from gen2real.rollout.interfaces import ArmState, HandState

#: an elbow-up arm pose well inside every limit and the workspace box
Q0 = np.array([0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])


class RecordingArm:
    """An arm backend that records every call and reports what the test sets."""

    name = "recording arm"
    address = "test"

    def __init__(self):
        self.calls: list[tuple] = []
        self.q = Q0.copy()
        self.protective_stop = False
        self.emergency_stop = False
        self.safety_mode = 1

    def state(self) -> ArmState:
        return ArmState(q=self.q.copy(), qd=np.zeros(6), T_base_tcp=ur5e.forward(self.q),
                        protective_stop=self.protective_stop, emergency_stop=self.emergency_stop,
                        safety_mode=self.safety_mode)  # fmt: skip

    def servo_j(self, q):
        self.calls.append(("servo_j", np.array(q)))
        self.q = np.array(q)

    def move_j(self, q, speed=0.3):
        self.calls.append(("move_j", np.array(q)))
        self.q = np.array(q)

    def servo_stop(self):
        self.calls.append(("servo_stop",))

    def stop_l(self):
        self.calls.append(("stop_l",))

    def close(self):
        pass

    def names(self) -> list[str]:
        return [c[0] for c in self.calls]


class RecordingHand:
    """A hand backend that records every call; FORCE_ACT and ERROR are what the test sets."""

    name = "recording hand"
    address = "test"

    def __init__(self):
        self.calls: list[tuple] = []
        self.force = np.zeros(6, dtype=int)
        self.error = np.zeros(6, dtype=int)

    def set_angles(self, a):
        self.calls.append(("set_angles", np.array(a)))

    def set_forces(self, f):
        self.calls.append(("set_forces", np.array(f)))

    def set_speeds(self, s):
        self.calls.append(("set_speeds", np.array(s)))

    def read(self) -> HandState:
        return HandState(angle=np.full(6, 1000), force=self.force.copy(), error=self.error.copy())

    def close(self):
        pass


@pytest.fixture
def arm():
    return RecordingArm()


@pytest.fixture
def hand():
    return RecordingHand()


@pytest.fixture(scope="module")
def quick():
    return load_config("quick")


@pytest.fixture(scope="module")
def box(quick):
    from gen2real.control.synthetic import box_task

    return box_task(quick.control, robot="inspire_right")
