"""``gen2real bench`` perception rows: seconds per frame of object tracking, hand fitting and
alignment on the demonstrator's clip (defects of the profile on, depth through the depth
stage's path); the hand fit also without its flip check, and camera motion by KISS-ICP alone
beside KISS-ICP + GICP refinement, with their errors against the true camera drift."""

from __future__ import annotations

import time

import numpy as np


def bench_perception(profile: str, object_id: str, demo, scene) -> dict:
    from gen2real.config import load_config
    from gen2real.depth.align import align_depth
    from gen2real.depth.mono_sim import emulate_network_depth
    from gen2real.objects import ObjectCatalog
    from gen2real.perception.align import align_interaction
    from gen2real.perception.hand_fit import HandFitter
    from gen2real.perception.parse import object_surfaces, parse_video

    cfg = load_config(profile)
    mesh = ObjectCatalog().get(object_id).load_mesh()
    m = (mesh.vertices, mesh.faces)
    rel, _ = emulate_network_depth(demo.depth, cfg.depth.mono_sim, 0)
    K, n = scene.camera.K, len(demo.rgb)
    depth, _ = align_depth(rel, scene.depth, cfg.depth.align, 0, K=K)
    parsed = parse_video(demo.rgb, depth, K, m, cfg.parse, 0, fps=demo.fps)  # the parse stage's own path
    hand, obj = parsed.hand.trajectory, parsed.object.trajectory
    t_obj, t_hand = parsed.object.seconds, parsed.hand.seconds
    truth = np.linalg.inv(demo.camera_poses[0]) @ demo.camera_poses
    out = {"frames": n, "object_s_per_frame": t_obj / n, "hand_s_per_frame": t_hand / n,
           "hand_flips": parsed.hand.method.count("flip")}  # fmt: skip
    # the peer: the same hand fit without its flip check (the same masks and object surfaces)
    plain = cfg.parse.hand.model_copy(update={"flip_every": 0})
    surfaces = object_surfaces(obj, m, plain.surface_points, 0)
    alone = HandFitter(K, plain, 0).fit(depth, parsed.hand_masks, parsed.object_masks, fps=demo.fps, surfaces=surfaces)
    out["hand_noflip_s_per_frame"] = alone.seconds / n
    for refine in ("none", "gicp"):
        acfg = cfg.align.model_copy(update={"camera": cfg.align.camera.model_copy(update={"refine": refine})})
        t0 = time.perf_counter()
        al = align_interaction(demo.rgb, depth, K, scene.T_world_camera, hand, obj, m, acfg, 0)
        err = np.linalg.norm(al.camera.T_cam0_cam[:, :3, 3] - truth[:, :3, 3], axis=1)
        out[refine] = {"s_per_frame": (time.perf_counter() - t0) / n, "camera_s_per_frame": al.seconds["camera_motion"] / n,  # noqa: E501
                       "camera_error_mm": float(err.mean() * 1000)}  # fmt: skip
    return out
