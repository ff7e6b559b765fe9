"""DexYCB (Chao et al., CVPR 2021) as PIOM training pairs, for users who have the dataset.

The layout read is the one DexYCB documents (its toolkit's ``dex_ycb.py`` and README)::

    <root>/<subject>/<sequence>/meta.yml               serials, num_frames, ycb_ids, ycb_grasp_ind,
                                                       mano_sides, mano_calib, extrinsics
    <root>/<subject>/<sequence>/<serial>/labels_%06d.npz
        pose_y   (num_obj, 3, 4) float32  each object's pose in that camera
        pose_m   (1, 51) float32          MANO: 3 global rotation + 45 PCA coefficients, 3 translation
        joint_3d (1, 21, 3) float32       the 21 joints in that camera, OpenPose order (-1: not labelled)
    <root>/calibration/extrinsics_<name>/extrinsics.yml   extrinsics: {serial: 12 floats, 3 x 4 camera → world}

The hand pose is stored in MANO's PCA space; turning it into the 45 joint axis-angles needs MANO's
``hands_components`` and ``hands_mean`` (flat_hand_mean off, as DexYCB fits it), which are under
MANO's licence: pass ``mano_path``, a pickle or ``.npz`` holding those two arrays as plain numpy
(the official ``MANO_RIGHT.pkl`` holds chumpy objects: convert it first). The wrist position comes
from ``joint_3d`` (its wrist joint; the keypoints follow from the pose by the hand model); a frame
whose joints are not labelled is invalid. Only right hands are read (the project's hand is a right hand).
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from gen2real.errors import Gen2RealError, MissingResourceError
from gen2real.piom.data import Pair, Poses, hold_invalid

#: DexYCB's object index (``ycb_ids``) → YCB id
YCB_CLASSES = {
    1: "002_master_chef_can", 2: "003_cracker_box", 3: "004_sugar_box", 4: "005_tomato_soup_can",
    5: "006_mustard_bottle", 6: "007_tuna_fish_can", 7: "008_pudding_box", 8: "009_gelatin_box",
    9: "010_potted_meat_can", 10: "011_banana", 11: "019_pitcher_base", 12: "021_bleach_cleanser",
    13: "024_bowl", 14: "025_mug", 15: "035_power_drill", 16: "036_wood_block", 17: "037_scissors",
    18: "040_large_marker", 19: "051_large_clamp", 20: "052_extra_large_clamp", 21: "061_foam_brick",
}  # fmt: skip
#: DexYCB's capture rate
FPS = 30.0


class DexYCBError(Gen2RealError, ValueError):
    """A DexYCB folder that does not have the documented layout."""


@dataclass(frozen=True)
class ManoPCA:
    """MANO's right-hand PCA basis: ``components`` (45, 45) and ``mean`` (45,)."""

    components: np.ndarray
    mean: np.ndarray

    @classmethod
    def load(cls, path: str | Path) -> ManoPCA:
        p = Path(path).expanduser()
        if not p.is_file():
            raise MissingResourceError(
                f"DexYCB's hand poses are MANO PCA coefficients: mano_path={str(p)!r} does not exist; pass MANO's "
                "hands_components and hands_mean as plain numpy (.npz or pickle), from MANO_RIGHT.pkl "
                "(https://mano.is.tue.mpg.de)"
            )
        try:
            if p.suffix == ".npz":
                with np.load(p) as z:
                    d = {k: z[k] for k in z.files}
            else:
                with open(p, "rb") as f:
                    d = pickle.load(f, encoding="latin1")
            comps, mean = np.asarray(d["hands_components"], float), np.asarray(d["hands_mean"], float)
        except ModuleNotFoundError as exc:
            raise MissingResourceError(
                f"{p} needs `{exc.name}` to unpickle (the official MANO file stores chumpy arrays): convert "
                "hands_components and hands_mean to plain numpy first"
            ) from None
        except (KeyError, OSError, ValueError, pickle.UnpicklingError) as exc:
            raise DexYCBError(f"{p}: no readable hands_components / hands_mean ({exc})") from None
        if comps.shape != (45, 45) or mean.shape != (45,):
            raise DexYCBError(f"{p}: hands_components {comps.shape} / hands_mean {mean.shape}, not (45, 45) / (45,)")
        return cls(comps, mean)

    def axis_angles(self, coeffs: np.ndarray) -> np.ndarray:
        """(..., 45) PCA coefficients → (..., 45) joint axis-angles."""
        return self.mean + np.asarray(coeffs) @ self.components


def _yaml(path: Path) -> dict:
    if not path.is_file():
        raise DexYCBError(f"DexYCB: {path} is missing")
    try:
        return yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise DexYCBError(f"DexYCB: {path} is not valid YAML ({exc})") from None


def sequences(root: str | Path) -> list[Path]:
    """Every ``<subject>/<sequence>`` folder of a DexYCB root that holds a ``meta.yml``."""
    root = Path(root).expanduser()
    if not root.is_dir():
        raise MissingResourceError(f"DexYCB root {root} does not exist; download DexYCB from https://dex-ycb.github.io")
    return sorted(p.parent for p in root.glob("*/*/meta.yml"))


def load_sequence(folder: str | Path, pca: ManoPCA, serial: str | None = None) -> Pair:
    """One DexYCB sequence as a PIOM pair (target only: DexYCB is the truth), in the world frame
    of its calibration; ``serial``: the camera whose labels are read (default the first).

    Raises:
        DexYCBError: a file of the layout is missing or malformed, or the hand is a left hand.
    """
    folder = Path(folder)
    meta = _yaml(folder / "meta.yml")
    try:
        serials, n = list(meta["serials"]), int(meta["num_frames"])
        ycb_id = YCB_CLASSES[int(meta["ycb_ids"][int(meta["ycb_grasp_ind"])])]
        side, ext_name = meta["mano_sides"][0], meta["extrinsics"]
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise DexYCBError(f"DexYCB: {folder / 'meta.yml'} lacks a documented field ({exc!r})") from None
    if side != "right":
        raise DexYCBError(f"DexYCB: {folder} is a {side} hand; only right hands are read")
    grasp = int(meta["ycb_grasp_ind"])
    serial = serial or serials[0]
    ext = _yaml(folder.parents[1] / "calibration" / f"extrinsics_{ext_name}" / "extrinsics.yml")
    try:
        T = np.eye(4)
        T[:3] = np.asarray(ext["extrinsics"][serial], float).reshape(3, 4)
    except (KeyError, ValueError) as exc:
        raise DexYCBError(f"DexYCB: extrinsics_{ext_name} has no 3 x 4 pose of camera {serial} ({exc!r})") from None
    wrist_t, wrist_R, joints = np.zeros((n, 3)), np.repeat(np.eye(3)[None], n, 0), np.zeros((n, 45))
    obj_t, obj_R = np.zeros((n, 3)), np.repeat(np.eye(3)[None], n, 0)
    hand_ok, obj_ok = np.zeros(n, bool), np.zeros(n, bool)
    for i in range(n):
        path = folder / serial / f"labels_{i:06d}.npz"
        try:
            with np.load(path) as z:
                pose_y, pose_m, joint_3d = z["pose_y"], z["pose_m"], z["joint_3d"]
        except (OSError, KeyError, ValueError) as exc:
            raise DexYCBError(f"DexYCB: {path} is missing or lacks pose_y / pose_m / joint_3d ({exc})") from None
        P = np.eye(4)
        P[:3] = pose_y[grasp]
        if np.abs(P[:3, :3]).sum() > 0:
            W = T @ P
            obj_R[i], obj_t[i], obj_ok[i] = W[:3, :3], W[:3, 3], True
        kp = np.asarray(joint_3d[0], float)
        if np.all(kp != -1) and np.any(pose_m != 0):
            wrist_R[i] = T[:3, :3] @ Rotation.from_rotvec(pose_m[0, :3]).as_matrix()
            joints[i] = pca.axis_angles(pose_m[0, 3:48])
            wrist_t[i] = T[:3, :3] @ kp[0] + T[:3, 3]
            hand_ok[i] = True
    if not hand_ok.any() or not obj_ok.any():
        raise DexYCBError(f"DexYCB: {folder} has no labelled frame of the hand or of the object")
    target = hold_invalid(Poses(wrist_t, wrist_R, joints, obj_t, obj_R, hand_ok, obj_ok))
    return Pair(ycb_id, target, None, f"dexycb/{folder.parent.name}/{folder.name}/{serial}")
