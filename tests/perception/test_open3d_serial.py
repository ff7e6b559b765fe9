"""open3d runs on one thread (gen2real/open3d_serial.py), so the same seeded RANSAC and the
same ICP give the same bits call after call, in a process whose thread setting is 2 (on two
TBB threads the ICP's answer changes in its last bits from call to call: isl-org/Open3D#7475)."""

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
