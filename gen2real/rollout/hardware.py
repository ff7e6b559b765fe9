"""The rollout on the real UR5e + RH56 (``rollout.backend=hardware``).

A dry run (the default) computes the trial the robot would run against the sim twin as the plant:
every command goes through the safety layer and into the log, and nothing connects to the robot.
With ``rollout.execute`` (``gen2real rollout --execute``, after its confirmation), the real drivers
(:class:`~gen2real.rollout.ur.URArm`, :class:`~gen2real.rollout.inspire.InspireHand`) get the same
commands through the same safety layer, whose checks then read the real robot's state (safety
status, ERROR and FORCE_ACT); the twin follows every command as the observer of the object (this
build has no camera driver: on hardware the object's pose is the twin's, open loop on the object).

The hand-eye calibration (``rollout.hardware.T_base_camera``, the camera in the arm's base frame)
places the base in the world where the flow's world frame meets the robot: the scene's camera
(``T_world_camera``) composed with it, ``T_world_base = T_world_camera @ inv(T_base_camera)``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from gen2real.config.schema import ControlConfig, HardwareConfig, RolloutConfig
from gen2real.control.env import GraspTask
from gen2real.rollout.interfaces import ArmState, HandState


def addresses(hw: HardwareConfig) -> tuple[str, str]:
    """Where the arm and the hand are (what the confirmation names)."""
    arm = f"{hw.arm_host} (RTDE :30004, control script :30003, dashboard :29999)"
    hand = (f"modbus-tcp://{hw.hand_host}:{hw.hand_port} unit {hw.hand_device_id}" if hw.hand_transport == "tcp"
            else f"modbus-rtu://{hw.hand_serial}@{hw.hand_baud} unit {hw.hand_device_id}")  # fmt: skip
    return arm, hand


def base_from_hand_eye(T_world_camera: np.ndarray, T_base_camera: tuple[float, ...]) -> tuple[float, ...]:
    """``rollout.base_T_world`` (x y z m, roll pitch yaw deg) from the hand-eye calibration."""
    from gen2real.geometry.transforms import pose6

    T = T_world_camera @ np.linalg.inv(pose6(T_base_camera))
    rpy = Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True)
    return tuple(float(x) for x in (*T[:3, 3], *rpy))


class TeeArm:
    """The real arm commanded, the twin's following; the state the safety layer reads is the real one."""

    def __init__(self, real, sim):
        self.real, self.sim = real, sim
        self.name, self.address = real.name, real.address

    def state(self) -> ArmState:
        return self.real.state()

    def servo_j(self, q) -> None:
        self.real.servo_j(q)
        self.sim.servo_j(q)

    def move_j(self, q, speed: float = 0.3) -> None:
        self.real.move_j(q, speed)
        self.sim.move_j(q, speed)

    def servo_stop(self) -> None:
        try:
            self.real.servo_stop()
        finally:
            self.sim.servo_stop()

    def stop_l(self) -> None:
        try:
            self.real.stop_l()
        finally:
            self.sim.stop_l()

    def close(self) -> None:
        self.real.close()


class TeeHand:
    """The real hand commanded, the twin's following; the registers read are the real ones."""

    def __init__(self, real, sim):
        self.real, self.sim = real, sim
        self.name, self.address = real.name, real.address

    def set_angles(self, a) -> None:
        self.real.set_angles(a)
        self.sim.set_angles(a)

    def set_forces(self, f) -> None:
        self.real.set_forces(f)
        self.sim.set_forces(f)

    def set_speeds(self, s) -> None:
        self.real.set_speeds(s)
        self.sim.set_speeds(s)

    def read(self) -> HandState:
        return self.real.read()

    def close(self) -> None:
        self.real.close()


def connect(hw: HardwareConfig, watchdog_s: float):
    """The real drivers (each fails with a clear error naming the address it could not reach)."""
    from gen2real.rollout.inspire import InspireHand
    from gen2real.rollout.ur import URArm

    hand = InspireHand(hw.hand_transport, host=hw.hand_host, port=hw.hand_port, serial=hw.hand_serial,
                       baud=hw.hand_baud, device_id=hw.hand_device_id)  # fmt: skip
    try:
        arm = URArm(hw.arm_host, frequency=hw.rtde_frequency, lookahead=hw.servo_lookahead_s, gain=hw.servo_gain,
                    watchdog_s=watchdog_s)  # fmt: skip
    except Exception:
        hand.close()
        raise
    hand.set_speeds([hw.hand_speed] * 6)
    hand.set_forces([hw.hand_force_set] * 6)
    return arm, hand


def run_hardware(task: GraspTask, control: ControlConfig, rollout: RolloutConfig, mode: str, policy_dir: Path | None,
                 seed: int, execute: bool, camera=None, drivers=None) -> tuple[dict, dict]:  # fmt: skip
    """The one trial the robot runs (the object where the scene has it): ``(recorded, timing
    samples)``. ``execute`` False: the dry run. ``drivers``: ``(arm, hand)`` to use instead of
    connecting (tests)."""
    from gen2real.rollout.loop import record_twin_rollout, twin_env

    if rollout.hardware.T_base_camera is not None:
        from gen2real.rollout.run import _camera

        _, T_world_camera = _camera(task)
        base = base_from_hand_eye(T_world_camera, rollout.hardware.T_base_camera)
        rollout = rollout.model_copy(update={"base_T_world": base})
    wrap = None
    real = None
    if execute:
        real = drivers or connect(rollout.hardware, rollout.safety.watchdog_s)

        def wrap(sim_arm, sim_hand):
            return TeeArm(real[0], sim_arm), TeeHand(real[1], sim_hand)

    env = twin_env(task, control, rollout, mode, seed, record=True)
    env.wrap_backends = wrap
    try:
        ro = record_twin_rollout(task, control, rollout, mode, policy_dir, seed, camera=camera, env=env,
                                 motion=(0.0, 0.0, 0.0))  # fmt: skip
    finally:
        if real is not None and drivers is None:
            for d in real:
                d.close()
    t = env.timing
    return ro, {"cycle": t.cycle, "ik_safety": t.ik_safety, "obs_to_command": t.obs_to_command}
