"""The safety layer, one test per rule: a command that breaks it is refused (never reaches the
backend), the arm is stopped, the hand goes back to its last safe angles, and the event says what
was commanded and why. No configuration can loosen a limit."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import time

import numpy as np
import pytest
from pydantic import ValidationError

from gen2real.config.schema import SafetyConfig
from gen2real.robot import ur5e
from gen2real.rollout.safety import SafetyLayer, SafetyStop
from tests.rollout.conftest import Q0

SAFE_HAND = np.array([900, 900, 900, 900, 900, 900])
#: rad: a pan step that moves the TCP a few micrometres, inside every limit
TINY = 1e-5


def _layer(arm, hand, **limits) -> SafetyLayer:
    layer = SafetyLayer(arm, hand, SafetyConfig(**limits))
    layer.start(Q0, SAFE_HAND)
    return layer


def _refused(layer: SafetyLayer, arm, command, rule: str, hand_command: bool = False):
    """``command`` raises SafetyStop(rule); the backend got no command after it, the arm a stop."""
    before = len(arm.calls)
    with pytest.raises(SafetyStop) as exc:
        (layer.hand_command if hand_command else layer.servo)(command)
    event = exc.value.event
    assert event.rule == rule, event
    assert arm.names()[before:] == ["servo_stop"], arm.calls[before:]  # refused, then the stop
    assert "arm servoStop" in event.action and layer.stopped is event
    with pytest.raises(SafetyStop):  # later commands are refused too
        layer.servo(Q0)
    layer.close()
    return event


def _step(q0: np.ndarray, joint: int, delta: float) -> np.ndarray:
    q = q0.copy()
    q[joint] += delta
    return q


def test_a_command_within_every_limit_is_sent(arm, hand):
    layer = _layer(arm, hand)
    layer.servo(_step(Q0, 0, TINY))
    layer.hand_command(SAFE_HAND - 10)
    assert arm.names() == ["servo_j"] and hand.calls[-1][0] == "set_angles"
    assert layer.events == [] and layer.cycles == 1
    layer.close()


def test_joint_limit(arm, hand):
    lim = 2 * np.pi
    q = Q0.copy()
    q[5] = lim - 0.001
    layer = SafetyLayer(arm, hand, SafetyConfig())
    layer.start(q, SAFE_HAND)
    e = _refused(layer, arm, _step(q, 5, 0.004), "joint_limit")
    assert "wrist_3" in e.detail and "past its limit" in e.detail


def test_joint_step_per_cycle(arm, hand):
    e = _refused(_layer(arm, hand), arm, _step(Q0, 1, 0.02), "joint_step")
    assert "shoulder_lift would move 0.0200 rad in one cycle" in e.detail


def test_workspace_box(arm, hand):
    layer = _layer(arm, hand, tcp_box_max=(0.85, 0.85, 0.3))  # tightened: the TCP of Q0 is above 0.3 m
    with pytest.raises(SafetyStop) as exc:
        layer.servo(Q0)
    assert exc.value.event.rule == "workspace" and "outside the box" in exc.value.event.detail
    assert arm.names() == ["servo_stop"]
    layer.close()


def test_tcp_speed(arm, hand):
    # shoulder_pan by 5 mrad in one 2 ms cycle: the TCP at ~1 m/s
    layer = _layer(arm, hand, tcp_speed=0.1)
    e = _refused(layer, arm, _step(Q0, 0, 0.005), "tcp_speed")
    assert "over the limit 0.1 m/s" in e.detail


def test_tcp_acceleration(arm, hand):
    layer = _layer(arm, hand, tcp_acceleration=5.0)
    e = _refused(layer, arm, _step(Q0, 0, 2e-4), "tcp_acceleration")  # from rest to ~0.05 m/s in one cycle
    assert "over the limit 5.0 m/s^2" in e.detail


def test_non_finite_command(arm, hand):
    q = Q0.copy()
    q[2] = np.nan
    _refused(_layer(arm, hand), arm, q, "non_finite")


def test_hand_force_limit(arm, hand):
    layer = _layer(arm, hand, hand_force=600)
    hand.force[3] = 650
    e = _refused(layer, arm, SAFE_HAND - 100, "hand_force", hand_command=True)
    assert "over the limit 600" in e.detail
    assert np.array_equal(hand.calls[-1][1], SAFE_HAND) and "last safe angles" in e.action  # back to the last safe


def test_hand_error_register(arm, hand):
    layer = _layer(arm, hand)
    layer.hand_command(SAFE_HAND - 50)
    hand.error[2] = 4
    e = _refused(layer, arm, SAFE_HAND - 100, "hand_error", hand_command=True)
    assert "ERROR register reads [0, 0, 4, 0, 0, 0]" in e.detail
    assert np.array_equal(hand.calls[-1][1], SAFE_HAND - 50)  # the last accepted command, not the refused one


def test_hand_command_out_of_range(arm, hand):
    _refused(_layer(arm, hand), arm, np.array([0, 0, 0, 0, 0, 1200]), "hand_command", hand_command=True)


@pytest.mark.parametrize(
    ("flag", "rule"), [("protective_stop", "protective_stop"), ("emergency_stop", "emergency_stop")]
)
def test_the_robots_own_stop_ends_the_run(arm, hand, flag, rule):
    layer = _layer(arm, hand)
    layer.servo(_step(Q0, 0, TINY))
    setattr(arm, flag, True)  # mid-run
    e = _refused(layer, arm, _step(Q0, 0, 2 * TINY), rule)
    assert "(the robot had stopped itself)" in e.action


def test_a_safety_mode_other_than_normal(arm, hand):
    layer = _layer(arm, hand)
    arm.safety_mode = 9  # violation
    assert "safety mode is 9" in _refused(layer, arm, Q0, "safety_mode").detail


def test_the_watchdog_stops_an_arm_nobody_commands(arm, hand):
    layer = _layer(arm, hand, watchdog_s=0.05)
    layer.servo(_step(Q0, 0, TINY))
    time.sleep(0.3)  # the policy hangs
    assert layer.stopped is not None and layer.stopped.rule == "watchdog"
    assert arm.names() == ["servo_j", "servo_stop"]
    with pytest.raises(SafetyStop):
        layer.servo(_step(Q0, 0, 2 * TINY))
    layer.close()


def _policy_process(conn):
    """A stand-in policy: answers each observation with a small joint step, forever."""
    q = Q0.copy()
    while True:
        conn.recv()
        q[0] += 1e-5
        conn.send(q.copy())


def test_a_killed_policy_process_is_stopped_by_the_watchdog(arm, hand):
    ctx = mp.get_context("spawn")
    here, there = ctx.Pipe()
    proc = ctx.Process(target=_policy_process, args=(there,), daemon=True)
    proc.start()
    layer = _layer(arm, hand)
    try:
        for _ in range(20):
            here.send("obs")
            layer.servo(here.recv())
        os.kill(proc.pid, signal.SIGKILL)
        killed = time.monotonic()
        here.send("obs")
        assert not here.poll(1.0)  # the policy is dead: no action comes
        assert layer.stopped is not None and layer.stopped.rule == "watchdog", layer.events
        assert "the policy hung or died" in layer.stopped.detail
        assert layer.stopped.t - (killed - layer._t0) < 0.3  # stopped within the bound (100 ms) and a poll
        assert arm.names()[-1] == "servo_stop" and arm.names().count("servo_j") == 20
    finally:
        layer.close()
        proc.join(timeout=5)


def test_the_watchdog_waits_for_the_first_command(arm, hand):
    """Between a motion's start and its first command (the first frame's perception) nothing trips."""
    layer = _layer(arm, hand, watchdog_s=0.05)
    time.sleep(0.2)
    assert layer.stopped is None
    layer.servo(_step(Q0, 0, TINY))
    layer.close()


@pytest.mark.parametrize("loose", [{"tcp_speed": 1.5}, {"hand_force": 1001}, {"watchdog_s": 1.0},
                                   {"max_joint_step": 0.1}, {"tcp_box_min": (-2.0, -0.85, 0.0)},
                                   {"tcp_box_max": (0.85, 0.85, 2.0)}, {"joint_speed_fraction": 1.2},
                                   {"tcp_acceleration": 50.0}])  # fmt: skip
def test_no_configuration_loosens_a_limit(loose):
    with pytest.raises(ValidationError, match="may only"):
        SafetyConfig(**loose)


def test_limits_can_be_tightened():
    cfg = SafetyConfig(tcp_speed=0.25, hand_force=400, tcp_box_max=(0.6, 0.6, 0.5), watchdog_s=0.05)
    assert cfg.tcp_speed == 0.25 and cfg.tcp_box_max == (0.6, 0.6, 0.5)


def test_no_field_switches_a_check_off():
    """Every field is a limit with a default; none is a switch."""
    assert all(not isinstance(v.default, bool) for v in SafetyConfig.model_fields.values())
    assert set(SafetyConfig.model_fields) == {
        "tcp_box_min",
        "tcp_box_max",
        "tcp_speed",
        "tcp_acceleration",
        "joint_speed_fraction",
        "max_joint_step",
        "hand_force",
        "watchdog_s",
    }


def test_the_step_limit_follows_the_joint_speed():
    layer = SafetyLayer(None, None, SafetyConfig(joint_speed_fraction=0.5))
    assert np.allclose(layer.step_max, np.minimum(0.0075, np.array(ur5e.MAX_SPEED) * 0.5 * 0.002 * 1.1))
