"""The safety layer: every arm and hand command of a rollout passes here, on every backend (the sim
twin included, so it is exercised by every twin trial and every test).

Per servo cycle (:meth:`SafetyLayer.servo`) it reads the arm (protective and emergency stop, safety
mode) and checks the commanded joints: finite, inside the joint limits, a step no larger than
``max_joint_step`` and the joint speed allows in one period, the TCP (forward kinematics of the
command) inside the workspace box, under the TCP speed and acceleration limits. Per hand command
(:meth:`SafetyLayer.hand_command`, at the policy's rate, the hand's own) it reads the hand's ERROR and
FORCE_ACT registers and checks the angles. A watchdog thread stops the arm when no fresh servo
command arrived within ``watchdog_s`` of the last one (a hung or killed policy); it counts from a
motion's first command.

On any violation the layer stops: ``servoStop`` (or ``stopL``) on the arm, the hand back to its
last accepted angles, the reason recorded as a :class:`SafetyEvent`, and :class:`SafetyStop`
raised; later commands are refused. No check can be switched off, and the limits come from
:class:`~gen2real.config.schema.SafetyConfig`, which only accepts values tighter than the defaults.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from gen2real.config.schema import SafetyConfig
from gen2real.errors import Gen2RealError
from gen2real.robot import ur5e
from gen2real.rollout.interfaces import ArmBackend, HandBackend

#: UR safety modes (RTDE ``safety_mode``) under which the arm may be commanded
NORMAL_SAFETY_MODES = frozenset({1, 2})  # normal, reduced


@dataclass(frozen=True)
class SafetyEvent:
    """One stop: when (s since the layer started), which rule, what was commanded, what was found,
    and what the layer did."""

    t: float
    rule: str
    commanded: str
    detail: str
    action: str

    def line(self) -> str:
        return (
            f"safety stop ({self.rule}) at t={self.t:.3f} s: {self.detail}; commanded {self.commanded}; {self.action}"
        )

    def as_dict(self) -> dict:
        return asdict(self)


class SafetyStop(Gen2RealError):
    """The safety layer stopped the robot (the event says why)."""

    def __init__(self, event: SafetyEvent):
        super().__init__(event.line())
        self.event = event


def _fmt(v: np.ndarray, digits: int = 4) -> str:
    return "[" + ", ".join(f"{x:.{digits}g}" for x in np.asarray(v, dtype=float).ravel()) + "]"


class SafetyLayer:
    """The checks between a rollout and its arm and hand backends.

    Args:
        arm, hand: the backends commands go to (after the checks).
        cfg: the limits.
        period: s, one servo cycle.
        T_flange_tcp: the TCP (the hand's wrist frame) on the flange.
        arm_limits: the arm's own joint limits (the joint checks use the tighter of these and cfg).
        clock: the watchdog's clock (wall time).
        hand_dofs: the hand's register count (the RH56: 6).
    """

    def __init__(self, arm: ArmBackend, hand: HandBackend, cfg: SafetyConfig, period: float = 1.0 / ur5e.SERVO_HZ,
                 T_flange_tcp: np.ndarray | None = None, arm_limits: ur5e.ArmLimits | None = None,
                 clock: Callable[[], float] = time.monotonic, hand_dofs: int = 6):  # fmt: skip
        self.arm, self.hand, self.cfg, self.period = arm, hand, cfg, period
        self.hand_dofs = hand_dofs
        self.T_flange_tcp = np.eye(4) if T_flange_tcp is None else np.asarray(T_flange_tcp, dtype=float)
        lim = arm_limits or ur5e.ArmLimits()
        self.q_max = np.array(lim.position)
        self.qd_max = np.array(lim.velocity) * cfg.joint_speed_fraction
        # the most a joint may move in one cycle: the step limit, and the joint speed over the period (10 % slack
        # for the interpolation's rounding)
        self.step_max = np.minimum(cfg.max_joint_step, self.qd_max * period * 1.1)
        self.box_lo, self.box_hi = np.array(cfg.tcp_box_min), np.array(cfg.tcp_box_max)
        self.clock = clock
        self.events: list[SafetyEvent] = []
        self.cycles = 0
        self.hand_commands = 0
        self.peak = {"tcp_speed": 0.0, "tcp_acceleration": 0.0, "joint_step": 0.0, "hand_force": 0.0}
        self._lock = threading.RLock()
        self._t0 = clock()
        self._q: np.ndarray | None = None
        self._p: np.ndarray | None = None
        self._v = np.zeros(3)
        self._hand_safe: np.ndarray | None = None
        self._last_command = clock()
        self._armed = False
        self._stopped: SafetyEvent | None = None
        self._watch: threading.Thread | None = None
        self._watching = threading.Event()

    # -- life cycle -----------------------------------------------------------------------------
    def start(self, q0: np.ndarray, hand0: np.ndarray | None = None) -> None:
        """A motion starts at rest at ``q0`` (the arm is there) with the hand at ``hand0``: the
        checks' history restarts and the watchdog runs."""
        with self._lock:
            self._check_joints(np.asarray(q0, dtype=float), "start", step=False)
            self._q = np.array(q0, dtype=float)
            self._p = self.tcp(self._q)[:3, 3]
            self._v = np.zeros(3)
            self._hand_safe = None if hand0 is None else np.array(hand0, dtype=int)
            self._armed = False  # the watchdog counts from the first servo command
            self._t0 = self._t0 if self.cycles else self.clock()
        if self._watch is None:
            self._watching.set()
            self._watch = threading.Thread(target=self._watchdog, name="gen2real-safety-watchdog", daemon=True)
            self._watch.start()

    def rest(self) -> None:
        """The motion ended (the arm at rest, nothing commanded on purpose): the watchdog waits for
        the next :meth:`start`."""
        with self._lock:
            self._q = None

    def close(self) -> None:
        """End the watchdog (the backends stay open: their owner closes them)."""
        self._watching.clear()
        if self._watch is not None:
            self._watch.join(timeout=2.0)
            self._watch = None

    @property
    def stopped(self) -> SafetyEvent | None:
        return self._stopped

    def tcp(self, q: np.ndarray) -> np.ndarray:
        """The TCP in the arm's base frame at joints ``q``."""
        return ur5e.forward(q) @ self.T_flange_tcp

    # -- the checks -----------------------------------------------------------------------------
    def servo(self, q: np.ndarray) -> None:
        """One servo cycle toward ``q``: read the arm, check the command, send it (or stop)."""
        with self._lock:
            if self._stopped is not None:
                raise SafetyStop(self._stopped)
            q = np.asarray(q, dtype=float)
            self._check_arm_state(q)
            self._check_joints(q, "servo", step=True)
            T = self.tcp(q)
            p = T[:3, 3]
            if np.any(p < self.box_lo) or np.any(p > self.box_hi):
                self._stop("workspace", q, f"the TCP would be at {_fmt(p)} m (base frame), outside the box "
                           f"{_fmt(self.box_lo)} .. {_fmt(self.box_hi)}")  # fmt: skip
            v = (p - self._p) / self.period
            speed = float(np.linalg.norm(v))
            if speed > self.cfg.tcp_speed:
                self._stop("tcp_speed", q, f"TCP speed {speed:.3f} m/s over the limit {self.cfg.tcp_speed} m/s")
            acc = float(np.linalg.norm(v - self._v) / self.period)
            if acc > self.cfg.tcp_acceleration:
                self._stop("tcp_acceleration", q, f"TCP acceleration {acc:.2f} m/s^2 over the limit "
                           f"{self.cfg.tcp_acceleration} m/s^2")  # fmt: skip
            self.arm.servo_j(q)
            self.peak["tcp_speed"] = max(self.peak["tcp_speed"], speed)
            self.peak["tcp_acceleration"] = max(self.peak["tcp_acceleration"], acc)
            self._q, self._p, self._v = q, p, v
            self._last_command = self.clock()
            self._armed = True
            self.cycles += 1

    def hand_command(self, angles: np.ndarray) -> None:
        """One hand command (ANGLE_SET, 0-1000, register order): read the hand, check, send."""
        with self._lock:
            if self._stopped is not None:
                raise SafetyStop(self._stopped)
            a = np.asarray(angles)
            state = self.hand.read()
            if np.any(np.asarray(state.error) != 0):
                self._stop("hand_error", a, f"the hand's ERROR register reads {_fmt(state.error)}", hand=True)
            force = np.asarray(state.force, dtype=float)
            self.peak["hand_force"] = max(self.peak["hand_force"], float(force.max(initial=0.0)))
            if np.any(force > self.cfg.hand_force):
                self._stop("hand_force", a, f"FORCE_ACT {_fmt(force)} over the limit {self.cfg.hand_force}", hand=True)
            if a.shape != (self.hand_dofs,) or not np.all(np.isfinite(a)) or np.any(a < 0) or np.any(a > 1000):
                self._stop("hand_command", a, f"ANGLE_SET needs {self.hand_dofs} finite values in 0-1000", hand=True)
            a = np.rint(a).astype(int)
            self.hand.set_angles(a)
            self._hand_safe = a
            self.hand_commands += 1

    def _check_arm_state(self, q: np.ndarray) -> None:
        s = self.arm.state()
        if s.emergency_stop:
            self._stop("emergency_stop", q, "the robot reports an emergency stop", send_stop=False)
        if s.protective_stop:
            self._stop("protective_stop", q, "the robot reports a protective stop", send_stop=False)
        if int(s.safety_mode) not in NORMAL_SAFETY_MODES:
            self._stop("safety_mode", q, f"the robot's safety mode is {s.safety_mode} (not normal)")

    def _check_joints(self, q: np.ndarray, what: str, step: bool) -> None:
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            self._stop("non_finite", q, f"the {what} command needs 6 finite joint angles")
        if np.any(np.abs(q) > self.q_max):
            j = int(np.argmax(np.abs(q) - self.q_max))
            self._stop("joint_limit", q, f"joint {ur5e.JOINTS[j]} at {q[j]:.4f} rad is past its limit "
                       f"+-{self.q_max[j]:.4f} rad")  # fmt: skip
        if step and self._q is not None:
            d = np.abs(q - self._q)
            self.peak["joint_step"] = max(self.peak["joint_step"], float(d.max()))
            if np.any(d > self.step_max):
                j = int(np.argmax(d - self.step_max))
                self._stop("joint_step", q, f"joint {ur5e.JOINTS[j]} would move {d[j]:.4f} rad in one cycle, over "
                           f"{self.step_max[j]:.4f} rad ({d[j] / self.period:.2f} rad/s)")  # fmt: skip

    # -- stopping -------------------------------------------------------------------------------
    def _stop(self, rule: str, commanded, detail: str, hand: bool = False, send_stop: bool = True) -> None:
        """Stop the robot, record why, raise :class:`SafetyStop`."""
        actions = []
        try:
            self.arm.servo_stop()
            actions.append("arm servoStop")
        except Exception as exc:  # the stop is attempted whatever failed before it
            actions.append(f"arm servoStop failed ({exc}); stopL")
            try:
                self.arm.stop_l()
            except Exception as exc2:
                actions.append(f"stopL failed ({exc2})")
        if not send_stop:
            actions[-1] += " (the robot had stopped itself)"
        if self._hand_safe is not None:
            try:
                self.hand.set_angles(self._hand_safe)
                actions.append(f"hand to its last safe angles {_fmt(self._hand_safe)}")
            except Exception as exc:
                actions.append(f"hand command failed ({exc})")
        event = SafetyEvent(t=round(self.clock() - self._t0, 4), rule=rule, commanded=_fmt(commanded),
                            detail=detail, action=", ".join(actions))  # fmt: skip
        self.events.append(event)
        self._stopped = event
        raise SafetyStop(event)

    def _watchdog(self) -> None:
        bound = self.cfg.watchdog_s
        while self._watching.is_set():
            time.sleep(bound / 5)
            with self._lock:
                if self._stopped is not None or self._q is None or not self._armed:
                    continue
                late = self.clock() - self._last_command
                if late > bound:
                    with contextlib.suppress(SafetyStop):
                        self._stop("watchdog", self._q, f"no fresh command for {late * 1000:.0f} ms (bound "
                                   f"{bound * 1000:.0f} ms): the policy hung or died")  # fmt: skip
