"""The sim twin: the UR5e + hand world, its closed loop (IK at 500 Hz behind the safety layer),
reachability, the base calibration error, the tracker source, the RolloutLog's MCAP, and the
hardware path's dry run and execution against the test's drivers."""

from __future__ import annotations

import numpy as np
import pytest

from gen2real.robot.arm_ik import UnreachableError
from gen2real.rollout.twin import TwinEnv


def _trial(env, act=None, seed=0, motion=None):
    obs, info = env.reset(seed=seed, options={"motion": motion} if motion else None)
    while True:
        a = np.zeros(env.action_space.shape) if act is None else act(obs)
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            return info


@pytest.fixture(scope="module")
def rollout_cfg(quick):
    return quick.rollout


@pytest.fixture(scope="module")
def control(quick):
    return quick.control.model_copy(update={"terminate_on_failure": False})


def test_the_twin_holds_the_arm_the_hand_and_the_scene(box, control, rollout_cfg):
    env = TwinEnv(box, control, rollout_cfg, mode="replay", seed=0)
    m = env.model
    arm = [m.joint(f"ur5e_{j}").id for j in ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")]
    assert len(arm) == 6 and env.n_servo == round(1 / (control.control_hz * 0.002))
    assert m.opt.timestep == pytest.approx(0.002)  # the physics steps at the servo's 500 Hz
    assert m.body("robot_wrist").parentid != 0  # the hand hangs on the flange, not the world
    # compliant: the floating wrist's joints are the mount's, driven by the training's law (MountLaw);
    # their damping stays in the model (implicit), no spring
    x = m.joint("robot_wrist_x").id
    assert env.mount is not None and m.jnt_stiffness[x] == 0.0
    assert m.dof_damping[m.jnt_dofadr[x]] == control.wrist_kv_pos
    assert env.nominal_q.shape == (env.reference.steps, 6)  # the whole demonstration was found reachable
    env.close()


def test_a_replayed_trial_tracks_its_wrist_and_passes_every_check(box, control, rollout_cfg):
    env = TwinEnv(box, control, rollout_cfg, mode="replay", seed=0, record_commands=True)
    info = _trial(env, seed=1)
    t = info["trial"]
    assert t["success"] and t["safety_rule"] == "" and not t["unreachable"], t
    err = np.array([np.linalg.norm(c["wrist_cmd"][:3, 3] - c["wrist"][:3, 3]) for c in env.commands])
    assert len(env.commands) == t["steps"] * env.n_servo  # every policy step is n_servo servo cycles
    assert np.median(err) < 0.002 and err.max() < 0.01, (np.median(err), err.max())
    assert env.safety.cycles == len(env.commands) and env.safety.hand_commands == t["steps"]
    assert 0 < t["peak_tcp_speed"] < rollout_cfg.safety.tcp_speed
    env.close()


def test_a_demonstration_out_of_reach_fails_before_any_motion(box, control, rollout_cfg):
    far = rollout_cfg.model_copy(update={"base_T_world": (-1.6, 0.0, 0.0, 0.0, 0.0, 180.0)})
    with pytest.raises(UnreachableError, match=r"frame 0 of \d+ is out of the arm's reach.*rollout.base_T_world"):
        TwinEnv(box, control, far, mode="replay", seed=0)


def test_each_trial_draws_the_base_within_its_tolerance(box, control, rollout_cfg):
    cfg = rollout_cfg.model_copy(update={"base_tolerance_m": 0.004, "base_tolerance_deg": 0.4})
    env = TwinEnv(box, control, cfg, mode="replay", seed=3)
    seen = []
    for seed in (1, 2):
        env.reset(seed=seed)
        d = env._calib
        assert np.abs(d[:3, 3]).max() < 0.02 and not np.allclose(d, np.eye(4))
        seen.append(d.copy())
        s = env.state()  # the policy sees the wrist where the controller believes it is
        obs = env._obs()  # of the current state, as believed
        assert np.allclose(obs[2 * 12 : 2 * 12 + 3], (np.linalg.inv(d) @ s["T_wrist"])[:3, 3], atol=1e-5)
    assert not np.allclose(seen[0], seen[1])
    env.close()


def test_the_command_delay_of_training_holds_the_last_command_first(box, control, rollout_cfg):
    """``control.randomize.action_delay_s`` reaches the twin as it reaches training: for the first
    cycles of each period the arm still servos toward the last command, and the hand gets its new
    command only when the delay has passed."""
    rnd = control.randomize.model_copy(update={"action_delay_s": (0.01, 0.01)})
    late = control.model_copy(update={"randomize": rnd})
    cfg = rollout_cfg.model_copy(update={"wrist": "interpolate"})  # the commanded flange is the interpolation
    env = TwinEnv(box, late, cfg, mode="replay", seed=0, record_commands=True)
    env.reset(seed=1)
    lag = round(0.01 / env.period)
    assert env.physics["action_delay_s"] == pytest.approx(0.01) and 0 < lag < env.n_servo
    sent = []
    send = env.safety.hand_command
    env.safety.hand_command = lambda reg: (sent.append(len(env.commands)), send(reg))[1]
    for _ in range(3):
        env.step(np.zeros(env.action_space.shape))
    n, cmds = env.n_servo, [c["wrist_cmd"] for c in env.commands]
    assert sent == [k * n + lag for k in range(3)]  # each period's hand command, ``lag`` cycles in
    for k in (1, 2):
        held = cmds[k * n : k * n + lag]
        assert all(np.allclose(c, cmds[k * n - 1]) for c in held)  # still the last period's target
        assert not np.allclose(cmds[k * n + lag], cmds[k * n - 1])  # then on to the new one
    env.close()


def test_a_protective_stop_mid_trial_ends_it_cleanly(box, control, rollout_cfg):
    env = TwinEnv(box, control, rollout_cfg, mode="replay", seed=0)
    env.reset(seed=1)
    for k in range(40):
        if k == 5:
            env.arm.protective_stop = True  # the robot stops itself (a collision, the pendant)
        _, _, term, trunc, info = env.step(np.zeros(env.action_space.shape))
        if term or trunc:
            break
    t = info["trial"]
    assert t["safety_rule"] == "protective_stop" and not t["success"]
    event, _ = env.events[0]
    assert event.rule == "protective_stop" and "hand to its last safe angles" in event.action
    assert env.arm.stopped and env.safety.cycles == 5 * env.n_servo  # nothing was commanded after the stop
    env.close()


def test_the_tracker_source_follows_the_object_on_the_twins_camera(box, control, rollout_cfg):
    from gen2real.rollout.tracking import TwinObjectTracker

    tracker = TwinObjectTracker()
    env = TwinEnv(box, control, rollout_cfg, mode="replay", seed=0, observe_object=tracker)
    info = _trial(env, seed=1)
    e = np.array(tracker.errors)
    assert info["trial"]["success"], info["trial"]
    assert len(e) == info["trial"]["steps"] + 1  # every observation, the reset's included
    assert np.median(e[:, 0]) < 0.003 and e[:, 0].max() < 0.01, e  # m (the box's rotation is ambiguous: a cube)
    env.close()


def test_a_recorded_trial_writes_the_rollout_log(box, control, rollout_cfg, tmp_path):
    from artifacts_schema.mcap_io import McapReader
    from artifacts_schema.rollout import read_rollout_info, write_rollout_mcap
    from gen2real.rollout.loop import record_twin_rollout
    from gen2real.rollout.plots import tracking_figure
    from gen2real.rollout.run import TwinCamera, _camera

    ro = record_twin_rollout(box, control, rollout_cfg, "replay", None, seed=4, camera=TwinCamera())
    assert ro["success"] and len(ro["cycles"]) == len(ro["steps"]) * 33 and len(ro["frames"]) == len(ro["steps"])
    ro["events"].append({"t": 0.5, "t_wall": 0.4, "rule": "tcp_speed", "commanded": "[...]", "detail": "injected",
                         "action": "arm servoStop"})  # fmt: skip
    K, T_wc = _camera(box)
    info = {"object_id": "box", "backend": "sim-twin", "executed": False, "robot": "inspire_right",
            "object_source": "sim", "criteria": {}, "summary": {}, "timing": {}, "base_T_world": [0] * 6,
            "mount": [0] * 6, "safety": {}}  # fmt: skip
    path = tmp_path / "rollout.mcap"
    write_rollout_mcap(path, info, [ro], {"stage": "rollout"}, {}, K=K, T_world_camera=T_wc)
    with McapReader(path) as r:
        counts = {}
        for m in r.messages():
            counts[m.topic] = counts.get(m.topic, 0) + 1
    n = len(ro["cycles"])
    assert (
        counts["/rollout/joint_states"] == counts["/rollout/wrist/commanded"] == counts["/rollout/wrist/reached"] == n
    )
    assert counts["/tf"] == counts["/camera/image"] == len(ro["steps"]) and counts["/safety/events"] == 1
    back = read_rollout_info(path)
    assert back["rollouts"][0]["cycles"] == n and back["events"][0]["rule"] == "tcp_speed"
    tracking_figure(tmp_path / "tracking.png", ro, "box")
    assert (tmp_path / "tracking.png").stat().st_size > 10_000


def test_the_hardware_dry_run_sends_nothing_and_execution_goes_through_the_drivers(box, control, rollout_cfg, arm):
    """Dry run: the twin is the plant, no driver exists. Execute (after the CLI's confirmation):
    the test's drivers, a recording arm and the RH56 driver against the emulator, get every command."""
    import socket

    from gen2real.rollout.hand_emulator import HandEmulator
    from gen2real.rollout.hardware import run_hardware
    from gen2real.rollout.inspire import InspireHand

    hw = rollout_cfg.model_copy(update={"backend": "hardware", "base_tolerance_m": 0.0, "base_tolerance_deg": 0.0})
    dry, _ = run_hardware(box, control, hw, "replay", None, seed=0, execute=False)
    assert dry["cycles"] and dry["trial"]["safety_rule"] == ""
    plant = TwinEnv(box, control, rollout_cfg, mode="replay", seed=0)  # the emulator's hand: a second twin's
    plant.reset(seed=0)
    emu = HandEmulator(plant.hand)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    emu.start_tcp("127.0.0.1", port)
    hand = InspireHand("tcp", host="127.0.0.1", port=port)
    try:
        ex, _ = run_hardware(box, control, hw.model_copy(update={"execute": True, "execution_id": "test"}), "replay",
                             None, seed=0, execute=True, drivers=(arm, hand))  # fmt: skip
    finally:
        hand.close()
        emu.stop()
    names = arm.names()
    assert names[0] == "move_j" and names.count("servo_j") == len(ex["cycles"]) == len(dry["cycles"])
    assert ex["hand_commands"] == ex["trial"]["steps"] and np.any(plant.hand.target > 0)  # ANGLE_SET reached the hand


def test_a_hand_without_a_driver_gets_registers_from_its_actuator_ranges(quick, control, rollout_cfg):
    from gen2real.control.synthetic import box_task

    task = box_task(quick.control, robot="tri_right")
    env = TwinEnv(task, control, rollout_cfg, mode="replay", seed=0)
    cal = env.twin.hand_calibration
    assert [d.actuator for d in cal.dofs] == list(task.robot.actuators) and len(cal.dofs) == 4
    info = _trial(env, seed=1)
    assert info["trial"]["safety_rule"] == "" and env.safety.hand_commands == info["trial"]["steps"]
    env.close()
