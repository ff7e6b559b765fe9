"""The real drivers against real protocol stacks on 127.0.0.1: the RH56 driver (pymodbus client)
against a pymodbus server whose registers the sim twin's hand drives (TCP, and RTU over a pty
pair), and the UR driver's receive side (ur-rtde) against a small RTDE peer."""

from __future__ import annotations

import socket
import time

import mujoco
import numpy as np
import pytest

from gen2real.rollout.hand_emulator import HandEmulator, pty_pair
from gen2real.rollout.inspire import REGISTERS, InspireHand, join_bytes, split_bytes
from gen2real.rollout.safety import SafetyLayer, SafetyStop


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def twin(box, quick):
    from gen2real.rollout.twin import TwinEnv

    env = TwinEnv(box, quick.control, quick.rollout, mode="replay", seed=0)
    env.reset(seed=0)
    yield env
    env.close()


def _advance(env, seconds: float) -> None:
    """The twin's world runs on: its hand follows ANGLE_SET at SPEED_SET's rate."""
    for _ in range(round(seconds / env.period)):
        env.hand.advance(env.period)
        mujoco.mj_step(env.model, env.data)


@pytest.fixture(params=["tcp", "rtu"])
def wired(request, twin):
    """(the driver, the emulator) over Modbus TCP on 127.0.0.1 or RTU over a pty pair."""
    emu = HandEmulator(twin.hand, device_id=1)
    close = None
    if request.param == "tcp":
        port = _free_port()
        emu.start_tcp("127.0.0.1", port)
        client = InspireHand("tcp", host="127.0.0.1", port=port, device_id=1)
    else:
        a, b, close = pty_pair()
        emu.start_rtu(a)
        client = InspireHand("rtu", serial=b, device_id=1)
    yield client, emu
    client.close()
    emu.stop()
    if close:
        close()


def test_registers_written_read_back_and_the_twin_hand_follows(wired, twin):
    client, _ = wired
    assert client.read_registers("HAND_ID", 1) == [1]
    client.set_speeds([1000] * 6)
    client.set_forces([500] * 6)
    target = np.array([200, 300, 400, 500, 600, 700])
    client.set_angles(target)
    assert client.read_registers("ANGLE_SET") == target.tolist()  # written, read back
    assert client.read_registers("FORCE_SET") == [500] * 6 and client.read_registers("SPEED_SET") == [1000] * 6
    assert np.array_equal(twin.hand.force_set, [500] * 6)
    before = client.read().angle
    _advance(twin, 0.1)
    mid = client.read().angle
    _advance(twin, 1.2)
    after = client.read().angle
    # ANGLE_ACT moves toward ANGLE_SET at the hand's speed (a full stroke in 0.8 s), then stays there
    assert np.all(np.abs(after - target) <= 15), (before, mid, after)
    moving = np.abs(before - target) > 200
    assert np.all(np.abs(mid - target)[moving] < np.abs(before - target)[moving])
    assert np.all(np.abs(mid - before)[moving] <= 0.1 / 0.8 * 1000 + 30)  # no faster than the stroke allows


def test_the_error_register_reaches_the_safety_layer(wired, twin, arm):
    client, emu = wired
    layer = SafetyLayer(arm, client, twin.rollout.safety)
    layer.start(np.array([0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]), np.array([900] * 6))
    layer.hand_command(np.array([850] * 6))
    emu.inject_error(4, 0x08)  # the thumb's bend stalls
    assert client.read().error.tolist() == [0, 0, 0, 0, 8, 0]
    with pytest.raises(SafetyStop) as exc:
        layer.hand_command(np.array([800] * 6))
    assert exc.value.event.rule == "hand_error"
    assert client.read_registers("ANGLE_SET") == [850] * 6  # back to the last safe angles, the refused one never sent
    layer.close()
    emu.injected[:] = 0


def test_byte_registers_pack_low_byte_first():
    assert join_bytes([1, 2, 3, 4, 5, 6]) == [0x0201, 0x0403, 0x0605]
    assert split_bytes([0x0201, 0x0403, 0x0605]).tolist() == [1, 2, 3, 4, 5, 6]
    assert REGISTERS["ANGLE_SET"] == 1486 and REGISTERS["ERROR"] == 1606


def test_no_hand_at_the_address_is_a_clear_error():
    from gen2real.errors import MissingResourceError

    with pytest.raises(MissingResourceError, match=r"no Inspire hand answers at modbus-tcp://127\.0\.0\.1"):
        InspireHand("tcp", host="127.0.0.1", port=_free_port(), timeout=0.2)


# -- the UR driver's receive side against an RTDE peer -----------------------------------------
#: the peer's address: RTDE's port is fixed (30004); a loopback address of its own keeps it clear
#: of anything on 127.0.0.1
PEER = "127.0.0.2"


@pytest.fixture(scope="module")
def peer():
    from gen2real.rollout.rtde_peer import start_peer

    proc, state = start_peer(PEER, 30004)
    yield PEER, state
    proc.terminate()
    proc.join(timeout=5)


def test_the_ur_driver_reads_the_robot_over_rtde(peer):
    from gen2real.rollout.rtde_peer import SAFETY_BITS
    from gen2real.rollout.ur import URArm

    host, state = peer
    q = [0.1, -1.4, 1.5, -1.6, -1.57, 0.3]
    state.set(actual_q=q, actual_TCP_pose=[0.4, -0.1, 0.3, 0.0, 3.1415, 0.0], timestamp=3.5)
    arm = URArm(host, frequency=500.0, control=False)
    try:
        time.sleep(0.1)
        s = arm.state()
        assert np.allclose(s.q, q) and np.allclose(s.T_base_tcp[:3, 3], [0.4, -0.1, 0.3])
        assert not s.protective_stop and not s.emergency_stop and s.safety_mode == 1
        state.set(safety_status_bits=1 << SAFETY_BITS["protective_stopped"], safety_mode=3)
        time.sleep(0.05)
        s = arm.state()
        assert s.protective_stop and s.safety_mode == 3
        state.set(safety_status_bits=1 << SAFETY_BITS["emergency_stopped"], safety_mode=7)
        time.sleep(0.05)
        assert arm.state().emergency_stop
        with pytest.raises(RuntimeError, match="read-only"):
            arm.servo_j(np.array(q))
    finally:
        state.set(safety_status_bits=1, safety_mode=1)
        arm.close()


class _ReceivedArm:
    """The safety layer's arm: state from the UR driver (RTDE), commands recorded (the control
    side needs a controller's script and dashboard ports; it is the arm interface the twin drives)."""

    name, address = "UR5e over RTDE", "127.0.0.1"

    def __init__(self, ur, recorder):
        self.ur, self.rec = ur, recorder

    def state(self):
        return self.ur.state()

    def servo_j(self, q):
        self.rec.servo_j(q)

    def move_j(self, q, speed=0.3):
        self.rec.move_j(q, speed)

    def servo_stop(self):
        self.rec.servo_stop()

    def stop_l(self):
        self.rec.stop_l()

    def close(self):
        self.ur.close()


def test_a_protective_stop_read_over_rtde_ends_the_run_cleanly(peer, arm, hand):
    from gen2real.config.schema import SafetyConfig
    from gen2real.rollout.rtde_peer import SAFETY_BITS
    from gen2real.rollout.ur import URArm

    host, state = peer
    q0 = np.array([0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])
    state.set(actual_q=q0.tolist(), safety_status_bits=1, safety_mode=1)
    ur = URArm(host, control=False)
    layer = SafetyLayer(_ReceivedArm(ur, arm), hand, SafetyConfig())
    layer.start(q0, np.array([900] * 6))
    try:
        q = q0.copy()
        for _ in range(10):
            q[0] += 1e-5
            layer.servo(q)
        state.set(safety_status_bits=1 << SAFETY_BITS["protective_stopped"], safety_mode=3)  # mid-run
        time.sleep(0.05)
        with pytest.raises(SafetyStop) as exc:
            for _ in range(50):
                q[0] += 1e-5
                layer.servo(q)
        assert exc.value.event.rule == "protective_stop"
        assert arm.names().count("servo_j") == 10 and arm.names()[-1] == "servo_stop"
    finally:
        layer.close()
        state.set(safety_status_bits=1, safety_mode=1)
        ur.close()


def test_no_controller_at_the_address_is_a_clear_error():
    from gen2real.errors import MissingResourceError
    from gen2real.rollout.ur import URArm

    with pytest.raises(MissingResourceError, match=r"no UR controller answers RTDE at 127\.0\.0\.3:30004"):
        URArm("127.0.0.3", control=False)  # nothing listens there
