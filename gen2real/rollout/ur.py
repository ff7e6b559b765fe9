"""The real UR5e through ``ur-rtde`` (an :class:`~gen2real.rollout.interfaces.ArmBackend`).

Receive side: ``RTDEReceiveInterface`` on RTDE (port 30004) with the variables the safety layer
reads every cycle (joints, TCP pose, safety mode and status bits). Control side:
``RTDEControlInterface`` (it uploads its script on port 30003 and uses the dashboard on 29999):
``servoJ`` each servo period between ``initPeriod`` and ``waitPeriod``, a controller-side watchdog
(``setWatchdog``, kicked every cycle) that stops the arm when this process stops commanding it,
``moveJ`` to a trial's start, ``servoStop`` / ``stopL`` to stop.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from gen2real.errors import MissingResourceError
from gen2real.rollout.interfaces import ArmState

#: what the receive interface asks the controller for
RECEIVE_VARIABLES = ["timestamp", "actual_q", "actual_qd", "actual_TCP_pose", "robot_mode", "safety_mode",
                     "safety_status_bits", "runtime_state", "robot_status_bits"]  # fmt: skip


def tcp_matrix(pose: list[float]) -> np.ndarray:
    """4 x 4 of a UR pose ``(x, y, z, rx, ry, rz)`` (rotation vector)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(pose[3:6]).as_matrix()
    T[:3, 3] = pose[:3]
    return T


def _modules():
    try:
        import rtde_control
        import rtde_receive
    except ImportError as exc:
        raise MissingResourceError(
            f"rollout.backend=hardware needs the ur-rtde package ({exc}); install it with pip install ur-rtde"
        ) from None
    return rtde_receive, rtde_control


class URArm:
    """A UR e-Series arm at ``host``.

    Args:
        host: the controller's address.
        frequency: Hz of RTDE and of the servo loop (the e-Series: 500).
        lookahead, gain: servoJ's lookahead time (s) and proportional gain.
        watchdog_s: the controller stops the arm when no command arrived within this (None: off).
        control: connect the control interface too (False: read only, e.g. a dry run's checks).
    """

    name = "UR5e (ur-rtde)"

    def __init__(self, host: str, frequency: float = 500.0, lookahead: float = 0.1, gain: float = 300.0,
                 watchdog_s: float | None = 0.1, control: bool = True):  # fmt: skip
        rtde_receive, rtde_control = _modules()
        self.address = f"{host}:30004"  # RTDE's port (ur-rtde's receive interface takes no other)
        self.period = 1.0 / frequency
        self.lookahead, self.gain = lookahead, gain
        try:
            self.receive = rtde_receive.RTDEReceiveInterface(host, frequency, RECEIVE_VARIABLES)
        except RuntimeError as exc:
            raise MissingResourceError(
                f"no UR controller answers RTDE at {host}:30004 ({exc}): check rollout.hardware.arm_host, the "
                "network, and that the robot is powered on"
            ) from None
        self.control = None
        if control:
            try:
                self.control = rtde_control.RTDEControlInterface(host, frequency)
            except RuntimeError as exc:
                self.receive.disconnect()
                raise MissingResourceError(
                    f"the UR controller at {host} refused the control interface ({exc}): put the robot in remote "
                    "control mode and check that ports 30003 and 29999 are reachable"
                ) from None
            if watchdog_s is not None:
                self.control.setWatchdog(1.0 / watchdog_s)
        self.commands = 0

    def state(self) -> ArmState:
        r = self.receive
        if not r.isConnected():
            raise ConnectionError(f"lost RTDE to the UR controller at {self.address}")
        return ArmState(q=np.array(r.getActualQ()), qd=np.array(r.getActualQd()),
                        T_base_tcp=tcp_matrix(r.getActualTCPPose()), protective_stop=bool(r.isProtectiveStopped()),
                        emergency_stop=bool(r.isEmergencyStopped()), safety_mode=int(r.getSafetyMode()),
                        timestamp=float(r.getTimestamp()))  # fmt: skip

    def _need_control(self):
        if self.control is None:
            raise RuntimeError(f"the arm at {self.address} was opened read-only")
        return self.control

    def servo_j(self, q: np.ndarray) -> None:
        c = self._need_control()
        t = c.initPeriod()
        c.servoJ([float(x) for x in q], 0.0, 0.0, self.period, self.lookahead, self.gain)
        c.kickWatchdog()
        c.waitPeriod(t)
        self.commands += 1

    def move_j(self, q: np.ndarray, speed: float = 0.3) -> None:
        self._need_control().moveJ([float(x) for x in q], float(speed), 0.5)

    def servo_stop(self) -> None:
        self._need_control().servoStop(4.0)

    def stop_l(self) -> None:
        self._need_control().stopL(2.0)

    def close(self) -> None:
        if self.control is not None:
            try:
                self.control.servoStop(4.0)
                self.control.stopScript()
            finally:
                self.control.disconnect()
        self.receive.disconnect()
