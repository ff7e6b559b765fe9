"""One object's rollout, whatever the backend (:func:`rollout_object`).

* ``sim-twin``: every variant over ``rollout.trials`` randomized twin trials
  (:func:`gen2real.rollout.loop.run_rollouts`), and ``record_rollouts`` of them recorded whole,
  with the camera.
* ``hardware``, dry run (the default): the trial the robot would run (the object where the scene
  has it, the base where the config puts it) computed against the sim twin as the plant, every
  command checked by the safety layer and logged; nothing is sent and no driver connects.
* ``hardware`` with ``execute``: that trial on the real UR5e and hand
  (:mod:`gen2real.rollout.hardware`), the twin following the same commands as the observer of the
  object (no camera driver here: the twin's object, or its tracker, stands in), every command
  through the same safety layer.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from gen2real.config.schema import ControlConfig, RolloutConfig
from gen2real.control.env import GraspTask
from gen2real.geometry.camera import intrinsics_from_fovy
from gen2real.rollout.loop import record_twin_rollout, run_rollouts, summarize_twin, timing_summary


@dataclass
class RolloutResult:
    trials: pd.DataFrame
    summary: dict
    info: dict
    recorded: list[dict]
    K: np.ndarray
    T_world_camera: np.ndarray

    def rows(self, floating: dict | None) -> list[dict]:
        """One table row per variant: the arm's success beside evaluate's floating wrist."""
        out = []
        for v, s in self.summary.items():
            f = (floating or {}).get(v)
            out.append({"variant": v, "trials": s["trials"], "success (arm)": s["success_rate"],
                        "success (floating)": f["success_rate"] if f else None, "safety stops": s["safety_stops"],
                        "unreachable": s["unreachable"]})  # fmt: skip
        return out


class TwinCamera:
    """The twin's scene camera as an RGB frame source (the RolloutLog's ``/camera/image``)."""

    def __init__(self):
        self._env = None

    def __call__(self, env) -> np.ndarray:
        import mujoco

        from gen2real.sim.scene_model import CAMERA

        if self._env is not env:
            cam = env.task.scene.camera
            self.renderer = mujoco.Renderer(env.model, height=cam.height, width=cam.width)
            self._env = env
        self.renderer.update_scene(env.data, camera=CAMERA)
        return self.renderer.render().copy()


def _camera(task: GraspTask):
    from gen2real.scene.stage import camera_pose, object_bounds

    cam = task.scene.camera
    fx, fy, cx, cy = intrinsics_from_fovy(cam.width, cam.height, cam.fovy_deg)
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    return K, camera_pose(task.scene, object_bounds(task.obj.parts, task.T_world_object0))


def _training_base(control: ControlConfig, rollout: RolloutConfig) -> dict:
    """Whether the policies were trained for this base: ``control.randomize`` draws the floating
    wrist's error about the base and with the tolerance the twin draws here. A mismatch is logged,
    and recorded in the RolloutLog's manifest; it does not stop the run (a base moved on purpose is
    an experiment)."""
    r = control.randomize
    same = (tuple(r.base_T_world) == tuple(rollout.base_T_world) and r.base_error_m == rollout.base_tolerance_m
            and r.base_error_deg == rollout.base_tolerance_deg)  # fmt: skip
    if not same:
        logging.getLogger(__name__).warning(
            "the policies were trained for a base at %s within %.4g m / %.3g deg; this rollout's base is at %s "
            "within %.4g m / %.3g deg", list(r.base_T_world), r.base_error_m, r.base_error_deg,
            list(rollout.base_T_world), rollout.base_tolerance_m, rollout.base_tolerance_deg)  # fmt: skip
    return {"trained_for_base": {"base_T_world": list(r.base_T_world), "error_m": r.base_error_m,
                                 "error_deg": r.base_error_deg, "matches_rollout": same}}  # fmt: skip


def rollout_object(task: GraspTask, control: ControlConfig, rollout: RolloutConfig, policies: dict[str, Path | None],
                   seed: int, progress=None, workers: int = 2) -> RolloutResult:  # fmt: skip
    K, T_world_camera = _camera(task)
    common = {"robot": task.robot.name, "object_source": rollout.object_source,
              "base_T_world": list(rollout.base_T_world), "mount": list(rollout.mount),
              "safety": rollout.safety.model_dump(mode="json"), **_training_base(control, rollout)}  # fmt: skip
    ticks = [0.0]

    def tick(_=None):
        if progress is not None:
            ticks[0] = min(ticks[0] + 2.0, 80.0)
            progress(ticks[0])

    if rollout.backend == "sim-twin":
        df, summary, timing = run_rollouts(task, control, rollout, policies, seed, workers=workers, progress=tick)
        recorded = [record_twin_rollout(task, control, rollout, v, f, seed + rollout.seed_offset + 7919 * (i + 1),
                                        camera=TwinCamera())
                    for v, f in policies.items() for i in range(rollout.record_rollouts)]  # fmt: skip
        info = {"backend": "sim-twin", "executed": False, "arm_address": "mujoco (sim twin)",
                "hand_address": "mujoco (sim twin)", "timing": timing, "summary": summary,
                "tracker": _tracker_summary(df)}  # fmt: skip
        return RolloutResult(df, summary, {**common, **info}, recorded, K, T_world_camera)
    from gen2real.rollout.hardware import addresses, run_hardware

    arm_at, hand_at = addresses(rollout.hardware)
    nominal = rollout.model_copy(update={"base_tolerance_m": 0.0, "base_tolerance_deg": 0.0})
    recorded, rows, timing = [], [], {}
    for v, f in policies.items():
        ro, env_timing = run_hardware(task, control, nominal, v, f, seed + rollout.seed_offset, execute=rollout.execute,
                                      camera=TwinCamera())  # fmt: skip
        recorded.append(ro)
        rows.append({"variant": v, "worker": 0, "trial": 0, "dx": 0.0, "dy": 0.0, "yaw_deg": 0.0,
                     "diverged": False, **(ro["trial"] or {"success": False})})  # fmt: skip
        timing = timing_summary(env_timing)
        tick()
    df = pd.DataFrame(rows)
    summary = {v: summarize_twin(df[df["variant"] == v], control.success) for v in policies}
    info = {"backend": "hardware", "executed": bool(rollout.execute), "arm_address": arm_at, "hand_address": hand_at,
            "timing": timing, "summary": summary, "tracker": None,
            "commands": {ro["mode"]: {"servo": len(ro["cycles"]), "hand": ro["hand_commands"]}
                         for ro in recorded}}  # fmt: skip
    return RolloutResult(df, summary, {**common, **info}, recorded, K, T_world_camera)


def _tracker_summary(df: pd.DataFrame) -> dict | None:
    if "tracker_error_m_p50" not in df:
        return None
    return {"position_error_m_p50": round(float(df["tracker_error_m_p50"].median()), 5),
            "position_error_m_max": round(float(df["tracker_error_m_max"].max()), 5),
            "rotation_error_deg_p50": round(float(df["tracker_error_deg_p50"].median()), 3),
            "rotation_error_deg_max": round(float(df["tracker_error_deg_max"].max()), 3),
            "lost_frames": int(df["tracker_lost"].sum())}  # fmt: skip
