"""Retargeting benchmark: a 120-frame human trajectory from the synthetic demonstrator (grasp
synthesis and motion planning, defects on, no rendering), retargeted

* by the project's solver as the stage runs it (free wrist, smoothness, restarts);
* hand joints only, wrist held, on the dex-urdf Inspire URDF: the project's solver, batched,
  beside ``dex-retargeting``'s position optimizer (nlopt SLSQP, warm-started frame to frame,
  its usual use), when that optional extra is installed; the same fingertip targets in the
  URDF's base frame, the fingertip error measured by one FK for both;
* and the fingertip FK itself: the compiled chain against pytorch-kinematics' FK.
"""

from __future__ import annotations

import statistics
from pathlib import Path

import numpy as np
import torch

from benchmarks.timing import repeat_seconds
from gen2real.robot import INSPIRE_ACTUATED, INSPIRE_COUPLINGS, INSPIRE_TIPS
from gen2real.trajectory import HandTrajectory

DEX_URDF = Path(__file__).resolve().parents[2] / "shared" / "assets" / "inspire_hand" / "inspire_hand_right.urdf"


def human_trajectory(object_id: str, profile: str, frames: int = 120, seed: int = 0) -> HandTrajectory:
    """A ``frames``-long human grasp of ``object_id`` as the synthetic demonstrator plans it,
    with its default defects (jitter, penetration); world frame, MANO-order keypoints."""
    import trimesh

    from gen2real.config import load_config
    from gen2real.demo.grasp import synthesize_grasp
    from gen2real.demo.language import StrategyBook
    from gen2real.demo.synthetic import apply_defects
    from gen2real.demo.trajectory import demo_motion
    from gen2real.hand import HandModel
    from gen2real.hand.limits import JointLimits
    from gen2real.objects import ObjectCatalog
    from gen2real.objects.collision import build_collision_asset

    cfg = load_config(profile)
    info = ObjectCatalog().get(object_id)
    mesh = info.load_mesh()
    record, _ = build_collision_asset(info, cfg.collision)
    T_obj = np.eye(4)
    T_obj[2, 3] = -float(mesh.bounds[0, 2])  # resting on the table, upright
    strategy = StrategyBook().choose(object_id, None, info.name)
    m = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    pts, fi = trimesh.sample.sample_surface(m, 6000, seed=seed)
    hand = HandModel(n_points=cfg.video.hand_points)
    grasp = synthesize_grasp(strategy, record.parts, (np.asarray(pts), np.asarray(m.face_normals[fi])),
                             -float(T_obj[2, 3]), seed, cfg.video.grasp, hand)  # fmt: skip
    fps = cfg.video.fps
    open_pose = JointLimits(dtype=torch.float64).flexion_pose(0.05).numpy()
    motion = demo_motion(grasp, T_obj, frames / fps, fps, cfg.video.phases, cfg.video.approach_distance,
                         cfg.video.lift_height, open_pose)  # fmt: skip
    rendered, _, _ = apply_defects(motion, np.eye(4), T_obj[:3, :3] @ np.asarray(strategy.approach),
                                   cfg.video.defects, np.random.default_rng(seed))  # fmt: skip
    return rendered.hand  # its keypoints are the jittered motion's own


def bench_retarget(profile: str = "default", object_id: str = "025_mug", repeats: int = 5) -> dict:
    from gen2real.config import load_config
    from gen2real.retarget.optimizer import Retargeter, RetargetWeights
    from gen2real.retarget.pipeline import retarget_hand
    from gen2real.robot.config import RobotConfig
    from gen2real.robot.kinematics import HandKinematics

    human = human_trajectory(object_id, profile)
    T = human.frames
    cfg = load_config(profile).retarget
    robot = RobotConfig.load(cfg.robot)
    kin = robot.build()
    args = (human, robot, cfg)
    full_out = retarget_hand(*args, kin=kin)  # warm-up, and the wrist poses for the hand-only task
    full = repeat_seconds(lambda: retarget_hand(*args, kin=kin), repeats)
    out: dict = {"frames": T, "object": object_id,
                 "stage_ms_per_frame": 1e3 * statistics.median(full) / T,
                 "stage_ms_per_frame_best": 1e3 * min(full) / T,
                 "stage_tip_error_mm": full_out.metrics["tip_error_mm_mean"]}  # fmt: skip

    # hand only, wrist held at the stage's solution, on the dex-urdf URDF
    tips_world = full_out.tip_targets  # (T, K, 3) in the robot's fingertip order
    Tw = full_out.T_world_wrist
    # the targets in the wrist frame, which is the URDF's base frame (the MJCF was written so;
    # tests/robot/test_inspire_model.py checks their fingertips agree)
    base = np.einsum("tji,tkj->tki", Tw[:, :3, :3], tips_world - Tw[:, None, :3, 3])
    ukin = HandKinematics(DEX_URDF, None, INSPIRE_ACTUATED, INSPIRE_COUPLINGS, INSPIRE_TIPS)
    targets = torch.as_tensor(base, dtype=ukin.dtype)
    eye = torch.eye(3, dtype=ukin.dtype).expand(T, 3, 3)
    zero = torch.zeros(T, 3, dtype=ukin.dtype)
    ours = Retargeter(ukin, RetargetWeights(joints=0.0, smooth=0.0, restarts=0), free_wrist=False)
    res = ours(targets, eye, wrist_t=zero)
    ours_t = repeat_seconds(lambda: ours(targets, eye, wrist_t=zero), repeats)

    def fk_error(actuated: torch.Tensor) -> float:
        return float((ukin.fingertips(actuated) - targets).norm(dim=-1).mean()) * 1e3

    out.update(ours_ms_per_frame=1e3 * statistics.median(ours_t) / T, ours_ms_per_frame_best=1e3 * min(ours_t) / T,
               ours_tip_error_mm=fk_error(res.actuated), ours_iterations=ours.last_iterations)  # fmt: skip
    try:
        from dex_retargeting.retargeting_config import RetargetingConfig
    except ImportError:
        out["dex"] = None
    else:
        import logging

        logging.getLogger("dex_retargeting").setLevel(logging.ERROR)
        dex_cfg = RetargetingConfig(
            type="position", urdf_path=str(DEX_URDF), target_joint_names=list(INSPIRE_ACTUATED),
            target_link_names=list(INSPIRE_TIPS), target_link_human_indices=np.arange(len(INSPIRE_TIPS)),
            add_dummy_free_joint=False, low_pass_alpha=-1,
        )  # fmt: skip
        qs: list = []

        def dex_run() -> None:
            r = dex_cfg.build()
            qs[:] = [r.retarget(base[i]) for i in range(T)]
            qs.append(r.joint_names)

        dex_run()  # warm-up
        dex_t = repeat_seconds(dex_run, max(1, repeats // 2))
        names = qs.pop()
        q = np.stack(qs)[:, [names.index(j) for j in ukin.actuated]]
        dex_ms = 1e3 * statistics.median(dex_t) / T
        out["dex"] = {"ms_per_frame": dex_ms, "ms_per_frame_best": 1e3 * min(dex_t) / T,
                      "tip_error_mm": fk_error(torch.as_tensor(q, dtype=ukin.dtype))}  # fmt: skip
        out["speedup"] = dex_ms / out["ours_ms_per_frame"]
        out["speedup_best"] = (1e3 * min(dex_t) / T) / out["ours_ms_per_frame_best"]

    # the FK inside the loop: compiled chain vs pytorch-kinematics
    a = kin.lower + (kin.upper - kin.lower) * torch.rand(T, len(kin.actuated), dtype=kin.dtype)
    n = 50
    comp = repeat_seconds(lambda: [kin.compiled(a, jacobian=True) for _ in range(n)], repeats)
    pk = repeat_seconds(lambda: [kin.chain.forward_kinematics(kin.full_joints(a)) for _ in range(n)], repeats)
    out["fk_compiled_ms"] = 1e3 * statistics.median(comp) / n
    out["fk_pk_ms"] = 1e3 * statistics.median(pk) / n
    return out
