"""Fit the robot config's joint map (scale, offset per robot joint) to the optimizer's own
solutions with the joint-similarity weight off, over every clean GroundTruth hand in the
store. Prints the fit and its correlation; the YAML is edited by hand from it.

    python scripts/fit_joint_map.py [--robot inspire_right] [--profile default]
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from artifacts_schema import GroundTruthRecord
from gen2real.config import load_config
from gen2real.hand.limits import JointLimits
from gen2real.hand.topology import JOINT_NAMES
from gen2real.home import Home
from gen2real.retarget.human import _COMPONENT
from gen2real.retarget.pipeline import retarget_hand
from gen2real.robot.config import RobotConfig
from gen2real.store import ArtifactStore


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="inspire_right")
    ap.add_argument("--profile", default="default")
    args = ap.parse_args()
    cfg = load_config(args.profile, [f"retarget.robot={args.robot}", "retarget.joint_weight=0"]).retarget
    robot = RobotConfig.load(cfg.robot)
    kin = robot.build()
    store = ArtifactStore(Home.from_env().store)
    xs = {e.robot: [] for e in robot.joint_map}
    ys = {e.robot: [] for e in robot.joint_map}
    for man in store.iter_manifests():
        if isinstance(man, tuple) or man.type != "GroundTruth":
            continue
        gt = GroundTruthRecord.read_mcap(store.get(man.id).path("ground_truth.mcap"))
        out = retarget_hand(gt.hand_clean, robot, cfg, kin=kin)
        local = JointLimits(dtype=torch.float64).to_local(torch.as_tensor(gt.hand_clean.pose)).numpy()
        for e in robot.joint_map:
            xs[e.robot].append(sum(local[:, JOINT_NAMES.index(j) - 1, _COMPONENT[e.component]] for j in e.human))
            ys[e.robot].append(out.actuators[:, robot.actuated.index(e.robot)])
        print(f"{gt.object_id}: {out.metrics['tip_error_mm_mean']:.2f} mm")
    for e in robot.joint_map:
        if not xs[e.robot]:
            raise SystemExit("no GroundTruth artifacts in the store: run `gen2real run OBJECT` first")
        x, y = np.concatenate(xs[e.robot]), np.concatenate(ys[e.robot])
        (k, b), *_ = np.linalg.lstsq(np.stack([x, np.ones_like(x)], 1), y, rcond=None)
        corr = np.corrcoef(x, y)[0, 1]
        print(f"{e.robot}: scale {k:.3f} offset {b:.3f} (corr {corr:.2f}; config {e.scale}, {e.offset})")


if __name__ == "__main__":
    main()
