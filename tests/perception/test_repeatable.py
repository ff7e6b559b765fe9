"""The registrations the parse and align stages rest on repeat to the bit, so the same inputs store
the same artifacts: open3d runs on one thread (gen2real/open3d_serial.py; on two TBB threads the
same ICP's answer changes in its last bits from call to call, and seeded RANSAC does not repeat:
isl-org/Open3D#7475), and so does KISS-ICP in the camera-motion estimate (on its automatic thread
count the same estimate gave four different answers in four calls here)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

SCRIPT = r"""
import json
import numpy as np
from gen2real.open3d_serial import o3d
reg = o3d.pipelines.registration
rng = np.random.default_rng(0)
pts = rng.uniform(-0.05, 0.05, (4000, 3)) * [1.0, 0.6, 0.3]
c, s = np.cos(0.7), np.sin(0.7)
moved = pts @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + [0.01, 0.02, 0.0] + rng.normal(0, 0.004, pts.shape)
moved[:1500] = rng.uniform(-0.06, 0.06, (1500, 3))  # outliers
src, dst = (o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p)) for p in (pts, moved))
for cloud in (src, dst):
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.01, max_nn=30))
feats = [reg.compute_fpfh_feature(x, o3d.geometry.KDTreeSearchParamHybrid(radius=0.025, max_nn=100))
         for x in (src, dst)]
out = []
for _ in range(4):
    o3d.utility.random.seed(3)
    glob = reg.registration_ransac_based_on_feature_matching(
        src, dst, feats[0], feats[1], True, 0.006, reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9)], reg.RANSACConvergenceCriteria(20000, 0.999))
    icp = reg.registration_icp(src, dst, 0.01, glob.transformation, reg.TransformationEstimationPointToPlane(),
                               reg.ICPConvergenceCriteria(max_iteration=30))
    out.append([np.asarray(glob.transformation).tobytes().hex(), np.asarray(icp.transformation).tobytes().hex()])
print(json.dumps({"results": out, "threads": o3d.utility.get_max_threads()}))
"""


def test_registration_repeats_to_the_bit_on_a_two_thread_setting():
    env = {**os.environ, "OMP_NUM_THREADS": "2", "GEN2REAL_THREADS": "2", "PYTHONPATH": str(REPO)}
    done = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=300,
                          check=True)  # fmt: skip
    doc = json.loads(done.stdout.strip().splitlines()[-1])
    assert doc["threads"] == 1
    assert len({r[0] for r in doc["results"]}) == 1, "seeded RANSAC differed from call to call"
    assert len({r[1] for r in doc["results"]}) == 1, "ICP from the same start differed from call to call"


def test_the_camera_motion_estimate_repeats_to_the_bit():
    import numpy as np

    from gen2real.config.schema import CameraMotionConfig
    from gen2real.perception.camera_motion import estimate_camera_motion

    H, W = 120, 160
    K = np.array([[150.0, 0, 80], [0, 150.0, 60], [0, 0, 1]])
    v, u = np.mgrid[0:H, 0:W]

    def frame(shift: float) -> np.ndarray:  # a wavy wall the camera slides along
        return (0.8 + 0.002 * (u - 80 + shift) + 0.05 * np.sin((u + shift) / 9.0) * np.cos(v / 7.0)).astype(np.float32)

    depth = np.stack([frame(0.8 * k) for k in range(6)])
    background = [np.ones((H, W), bool) for _ in range(len(depth))]
    for mode in ("keyframe", "odometry"):
        cfg = CameraMotionConfig(mode=mode, refine="none")
        runs = {estimate_camera_motion(depth, K, background, cfg, seed=0).T_cam0_cam.tobytes() for _ in range(4)}
        assert len(runs) == 1, f"{mode}: the same camera-motion estimate differed from call to call"
