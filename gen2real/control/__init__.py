"""Stages 7 and 8: the MuJoCo grasping environment, the anchor-based residual PPO policy and
its evaluation under the paper's success criteria."""

#: bump when the environment, reward or success rules change (Policy and EvalReport recompute);
#: 4: observation and action sizes from the robot config, recorded in Policy and EvalReport;
#: 5: the wrist's calibration error drawn per trial (control.randomize), the policy sees the believed wrist
#: 6: that error drawn as the twin draws its base: about the arm base (control.randomize.base_*)
#: 7: a residual policy that keeps its step-0 checkpoint keeps anchor replay exactly (train.zero_residual)
#: 8: the grasp search keeps the grasp most successful in randomized replay trials (anchor.search_trials)
#: 9: randomized physics (friction, mass, CoM, hand gains, delay, sensor noise); fingertip contacts on the part
#: 10: a parsed rest pose set onto the object's nearest stable pose
#: 11: a body of revolution's spin left out of its reference and rotation errors; the anchor's stand-off, its
#:     fingers timed to touch together, the search's aimed wrists
#: 12: the object reference starts at the resting pose and holds it until the lift (control.rest_reference)
#: 13: the grasp search prefers the fingertips on the instruction's part (anchor.search_part_slack)
#: 14: thumb-index pinches aimed at the part join the search when no grasp reaches it (anchor.search_pinch_share)
#: 15: where no pinch of the part clears the table with the wrist held, pinches whose pads rest on the table
#:     and whose wrist descends as they close (anchor.pinch_descent_m)
#: 16: a randomized centre of mass stays inside the object's support on the table (a lying marker rolled away)
CONTROL_STAGE_VERSION = "16"


def grasp_task(robot, robot_traj, T_world_object_ref, obj, scene_cfg, T_world_object0, cfg, symmetry_axis=None,
               part=None, grasp_type=None):  # fmt: skip
    """A :class:`~gen2real.control.env.GraspTask` from a RobotTrajectory record (the anchor),
    the object reference poses (T, 4, 4) at the same frames, the object and its resting pose.
    With ``cfg.rest_reference`` the object reference starts at the resting pose and stays there
    until the demonstration lifts it (:func:`~gen2real.control.reference.rest_based`).
    ``symmetry_axis`` (object frame), a body of revolution's: the reference's spin about it (which
    no camera sees: a parse's is noise) is replaced by the resting pose's. ``part``, the
    instruction's :class:`~gen2real.demo.language.PartRegion`: trials count the fingertips'
    contacts on it, and the anchor's grasp search prefers the grasp that puts them there;
    ``grasp_type`` the strategy's (``"pinch"``: the search also tries thumb-index pinches of the part)."""
    from gen2real.control.env import GraspTask
    from gen2real.control.reference import Reference, rest_based

    if cfg.rest_reference:
        T_world_object_ref = rest_based(robot_traj.times, T_world_object_ref, T_world_object0,
                                        cfg.anchor.lift_threshold, cfg.reference_join_seconds)  # fmt: skip
    if symmetry_axis is not None:
        import numpy as np

        from gen2real.objects.symmetry import spin_free

        T_world_object_ref = np.array(T_world_object_ref, dtype=np.float64)
        axis = np.asarray(symmetry_axis, dtype=np.float64)
        T_world_object_ref[:, :3, :3] = spin_free(T_world_object_ref[:, :3, :3], T_world_object0[:3, :3], axis)
        symmetry_axis = tuple(float(x) for x in axis)

    ref = Reference.from_demo(robot_traj.times, robot_traj.T_world_wrist, robot_traj.joints, robot_traj.actuators,
                              T_world_object_ref, cfg.control_hz, cfg.hold_seconds)  # fmt: skip
    task = GraspTask(
        robot=robot,
        obj=obj,
        scene=scene_cfg,
        T_world_object0=T_world_object0,
        reference=ref,
        symmetry_axis=symmetry_axis,
        part=part,
        grasp_type=grasp_type,
    )
    return with_closure(task, cfg)


def with_closure(task, cfg):
    """``task`` with its anchor closed on the object (:mod:`gen2real.control.anchor`) when
    ``cfg.anchor.closure`` is on; the closure report goes to ``task.closure``."""
    from dataclasses import replace

    from gen2real.control.anchor import close_grasp
    from gen2real.control.env import GraspEnv

    if not cfg.anchor.closure:
        return task
    from gen2real.config.schema import RandomizeConfig

    randomized = cfg
    cfg = cfg.model_copy(update={"randomize": RandomizeConfig.none()})  # the anchor is closed in the nominal world
    env = GraspEnv(task, cfg, mode="replay")
    sim = trials = None
    if cfg.anchor.search_candidates > 0:  # the lift test replays whole trials
        sim = GraspEnv(task, cfg.model_copy(update={"terminate_on_failure": False}), mode="replay")
        if cfg.anchor.search_trials > 0:  # its robustness trials: training's randomized world
            trials = GraspEnv(task, randomized.model_copy(update={"terminate_on_failure": True}), mode="replay")
    ref, report = close_grasp(env, task.reference, task.robot, cfg.anchor, task.T_world_object0, sim=sim,
                              trials=trials)  # fmt: skip
    return replace(task, reference=ref, closure=None if report is None else report.as_dict())
