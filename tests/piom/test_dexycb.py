"""The DexYCB loader on a tiny fixture in DexYCB's documented layout, written by the test."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from gen2real.errors import MissingResourceError
from gen2real.piom.dexycb import DexYCBError, ManoPCA, load_sequence, sequences

SERIAL = "836212060125"


def _write(root, frames=5, side="right", unlabelled=(3,)):
    """One subject, one sequence of a mustard bottle (DexYCB object 5), one camera."""
    seq = root / "20200709-subject-01" / "20200709_141754"
    (seq / SERIAL).mkdir(parents=True)
    meta = {"serials": [SERIAL], "num_frames": frames, "ycb_ids": [2, 5], "ycb_grasp_ind": 1, "mano_sides": [side],
            "mano_calib": ["mano_20200709_140042_subject-01_right"], "extrinsics": "20200702_151821"}  # fmt: skip
    (seq / "meta.yml").write_text(yaml.safe_dump(meta))
    ext = root / "calibration" / "extrinsics_20200702_151821"
    ext.mkdir(parents=True)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("x", 90, degrees=True).as_matrix()
    T[:3, 3] = [0.1, -0.2, 0.5]
    (ext / "extrinsics.yml").write_text(yaml.safe_dump({"extrinsics": {SERIAL: T[:3].reshape(-1).tolist()},
                                                        "master": SERIAL}))  # fmt: skip
    truth = []
    for i in range(frames):
        pose_y = np.zeros((2, 3, 4), np.float32)
        obj = np.eye(4)
        obj[:3, 3] = [0.0, 0.02 * i, 0.6]
        pose_y[1] = obj[:3]
        pose_y[0] = np.eye(4)[:3]
        pose_m = np.zeros((1, 51), np.float32)
        pose_m[0, :3] = [0.1, 0.2, 0.3]
        pose_m[0, 3:48] = 0.01 * (i + 1)
        pose_m[0, 48:] = [0.0, 0.0, 0.55]
        joint_3d = np.arange(63, dtype=np.float32).reshape(1, 21, 3) / 100.0 + i * 0.001
        if i in unlabelled:
            joint_3d[:] = -1.0
            pose_m[:] = 0.0
        np.savez(seq / SERIAL / f"labels_{i:06d}.npz", seg=np.zeros((4, 4), np.uint8), pose_y=pose_y, pose_m=pose_m,
                 joint_3d=joint_3d, joint_2d=np.zeros((1, 21, 2), np.float32))  # fmt: skip
        truth.append((T @ obj, joint_3d[0, 0]))
    mano = root / "mano_pca.npz"
    np.savez(mano, hands_components=2.0 * np.eye(45), hands_mean=np.full(45, 0.1))
    return seq, T, truth, mano


def test_a_sequence_in_the_documented_layout_becomes_a_world_frame_pair(tmp_path):
    seq, T, truth, mano = _write(tmp_path)
    assert sequences(tmp_path) == [seq]
    pair = load_sequence(seq, ManoPCA.load(mano))
    assert pair.object_id == "006_mustard_bottle" and pair.source is None
    t = pair.target
    assert t.frames == 5 and t.hand_valid.tolist() == [True, True, True, False, True]
    assert np.allclose(t.object_t[2], truth[2][0][:3, 3]) and np.allclose(t.object_R[2], truth[2][0][:3, :3])
    assert np.allclose(t.wrist_t[1], T[:3, :3] @ truth[1][1] + T[:3, 3], atol=1e-6)  # the labelled wrist joint
    assert np.allclose(t.joints[0], 0.1 + 2.0 * 0.01)  # mean + PCA coefficients @ components
    assert np.allclose(t.wrist_t[3], t.wrist_t[2])  # the unlabelled frame holds the last labelled one
    R0 = T[:3, :3] @ Rotation.from_rotvec([0.1, 0.2, 0.3]).as_matrix()
    assert np.allclose(t.wrist_R[0], R0, atol=1e-6)


def test_what_is_missing_is_named(tmp_path):
    seq, _, _, mano = _write(tmp_path)
    with pytest.raises(MissingResourceError, match=r"MANO PCA coefficients.*hands_components"):
        ManoPCA.load(tmp_path / "MANO_RIGHT.pkl")
    with pytest.raises(MissingResourceError, match=r"DexYCB root .* does not exist"):
        sequences(tmp_path / "nowhere")
    (seq / SERIAL / "labels_000002.npz").unlink()
    with pytest.raises(DexYCBError, match=r"labels_000002.npz is missing"):
        load_sequence(seq, ManoPCA.load(mano))


def test_a_left_hand_is_refused(tmp_path):
    seq, _, _, mano = _write(tmp_path, side="left")
    with pytest.raises(DexYCBError, match="left hand"):
        load_sequence(seq, ManoPCA.load(mano))
