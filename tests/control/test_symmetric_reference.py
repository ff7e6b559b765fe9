"""A body of revolution's reference (gen2real.control.grasp_task with a symmetry axis): the
spin a parse cannot see is dropped, and it fails no trial."""

from types import SimpleNamespace

import numpy as np
from scipy.spatial.transform import Rotation

from gen2real.config.schema import RandomizeConfig
from gen2real.control import grasp_task
from gen2real.control.env import GraspEnv
from gen2real.control.synthetic import can_task


def _spun_can(control_cfg, axis):
    """The synthetic can standing still while its reference spins 40 degrees about its axis and back
    (as a parse registers a can), the hand held well away from it."""
    base = can_task(control_cfg)
    ref = base.reference
    spin = 40.0 * np.sin(np.linspace(0.0, np.pi, ref.steps))
    T_obj = np.repeat(base.T_world_object0[None], ref.steps, axis=0)
    T_obj[:, :3, :3] = Rotation.from_euler("z", spin[:, None], degrees=True).as_matrix()
    T_w = ref.T_world_wrist.copy()
    T_w[:, 0, 3] -= 0.2
    demo = SimpleNamespace(times=ref.dt * np.arange(ref.steps), T_world_wrist=T_w, joints=ref.joints,
                           actuators=ref.actuated)  # fmt: skip
    anchor = control_cfg.anchor.model_copy(update={"closure": False})
    cfg = control_cfg.model_copy(
        update={"anchor": anchor, "randomize": RandomizeConfig.none(), "terminate_on_failure": False}
    )
    return grasp_task(base.robot, demo, T_obj, base.obj, base.scene, base.T_world_object0, cfg, axis), cfg


def _replay(task, cfg):
    env = GraspEnv(task, cfg, mode="replay")
    env.reset(options={"motion": (0.0, 0.0, 0.0)})
    while True:
        _, _, term, trunc, info = env.step(np.zeros(env.action_space.shape))
        if term or trunc:
            return info["trial"]


def test_a_body_of_revolution_loses_its_unseen_spin_and_passes(control_cfg):
    task, cfg = _spun_can(control_cfg, (0.0, 0.0, 1.0))
    R = task.reference.T_world_object[:, :3, :3]
    assert np.allclose(R, task.T_world_object0[:3, :3], atol=1e-9)  # the spin is gone from the reference
    assert task.symmetry_axis == (0.0, 0.0, 1.0)
    trial = _replay(task, cfg)
    assert trial["success"] and trial["max_rotation_deg"] < 2.0, trial
    # the same reference, the object taken as no body of revolution: the spin fails the trial
    plain, _ = _spun_can(control_cfg, None)
    assert plain.symmetry_axis is None
    assert not _replay(plain, cfg)["success"]
