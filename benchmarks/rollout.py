"""``gen2real bench --only rollout``: the arm's servo step (gen2real/robot/arm_ik.py) against the
UR's 2 ms period at 500 Hz: differential IK of the UR5e's flange with mink, one step per period,
along a 10 cm circle at 16 cm/s (the safety layer and the hand are not in it yet)."""

from __future__ import annotations

import math
import time

import numpy as np


def bench_rollout(steps: int = 2000) -> dict:
    """p50 / p99 / max of one IK step (ms) over ``steps`` servo periods, and the tracking error."""
    import mujoco

    from gen2real.robot import ur5e
    from gen2real.robot.arm_ik import ArmIK, pose_error

    ik = ArmIK(mujoco.MjModel.from_xml_string(ur5e.arm_only_model()))
    q = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
    T0 = ik.flange(q)
    times, errors = [], []
    for k in range(steps):
        s = k / ur5e.SERVO_HZ
        T = T0.copy()
        T[:3, 3] += [0.1 * math.cos(math.pi * s) - 0.1, 0.1 * math.sin(math.pi * s), 0.0]
        t0 = time.perf_counter()
        q = ik.step(q, T)
        times.append(time.perf_counter() - t0)
        errors.append(pose_error(ik.flange(q), T)[0])
    ms = np.array(times[50:]) * 1e3  # past the first steps' warm-up
    period_ms = 1e3 / ur5e.SERVO_HZ
    p99 = float(np.percentile(ms, 99))
    return {"steps": steps, "p50_ms": float(np.percentile(ms, 50)), "p99_ms": p99, "max_ms": float(ms.max()),
            "period_ms": period_ms, "p99_vs_period": p99 / period_ms,
            "max_error_mm": float(max(errors[100:]) * 1e3)}  # fmt: skip
