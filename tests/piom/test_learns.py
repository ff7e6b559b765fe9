"""It learns: a few steps on a tiny set lower PIOM's loss, and the refined trajectory of a freshly
perturbed clean one is closer to the clean one than the input was (seconds, on the CPU)."""

from __future__ import annotations

import numpy as np
import torch

from gen2real.piom.configuration import PIOMAugmentConfig, PIOMConfig, PIOMPerturbConfig, PIOMTrainConfig
from gen2real.piom.data import Pair, perturb
from gen2real.piom.modeling import PIOM
from gen2real.piom.refine import refine_with_model
from gen2real.piom.train import TrainLog, run_epochs
from tests.piom.synthetic import clean_sequence, sphere_asset
from tests.piom.test_model import SMALL

# per-frame noise only: what a few steps can learn to remove (bias and drift need the full training)
NOISE = PIOMPerturbConfig(drift_m=0.0, drift_rad=0.0, bias_m=0.0, bias_rad=0.0, joint_bias_rad=0.0,
                          invalid_fraction=(0.0, 0.0), wrist_noise_m=0.01, object_noise_m=0.005,
                          scale=(1.0, 1.0))  # fmt: skip
STILL = PIOMAugmentConfig(rotation="none", translation_m=0.0, scale=(1.0, 1.0), time_scale=(1.0, 1.0))


def _errors(hand, obj, truth_hand, truth_obj):
    kp = np.linalg.norm(hand.keypoints - truth_hand.keypoints, axis=-1).mean() * 1e3
    ob = np.linalg.norm(obj.T_object[:, :3, 3] - truth_obj.T_object[:, :3, 3], axis=-1).mean() * 1e3
    return kp, ob


def test_a_few_steps_lower_the_loss_and_bring_a_perturbed_trajectory_closer_to_the_clean_one():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    cfg = PIOMConfig(model=SMALL, perturb=NOISE, augment=STILL, train=PIOMTrainConfig(batch_size=4, max_frames=32))
    asset = sphere_asset(SMALL.object_points, SMALL.object_keypoints)
    cleans = [clean_sequence(rng, 30) for _ in range(4)]
    pairs = [Pair("sphere", c, perturb(c, NOISE, rng)) for c in cleans for _ in range(2)]
    model = PIOM(SMALL)
    log = TrainLog()
    run_epochs(model, pairs, {"sphere": asset}, cfg, epochs=60, lr=3e-3, phase="pretrain", rng=rng, log=log)
    first, last = log.frame().total.iloc[0], log.frame().total.iloc[-1]
    assert last < 0.6 * first, (first, last)  # measured: 0.018 → 0.008 (the smoothed start is already lower)

    for clean in cleans[:2]:  # a perturbation it never saw
        noisy = perturb(clean, NOISE, np.random.default_rng(5))
        th, to = clean.trajectories(15.0)
        nh, no = noisy.trajectories(15.0)
        rh, ro = refine_with_model(nh, no, model, asset)
        before, after = _errors(nh, no, th, to), _errors(rh, ro, th, to)
        assert after[0] < before[0] and after[1] < before[1], (before, after)  # measured: 17.4 → 11.4, 8.2 → 4.9 mm
