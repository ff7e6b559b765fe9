"""Optional backend: the licensed MANO model through ``smplx``, behind the same interface.

MANO's files are under their own licence and ``smplx``'s code is non-commercial, so neither
ships with gen2real. A user who has them passes the path of ``MANO_RIGHT.pkl``; anything
missing is a clear :class:`~gen2real.errors.MissingResourceError`, never a silent fallback
to the project's own hand.
"""

from __future__ import annotations

from pathlib import Path

import torch

from gen2real.errors import MissingResourceError
from gen2real.hand.model import HandOutput

_HOW = (
    "Register at https://mano.is.tue.mpg.de, download MANO_RIGHT.pkl, `pip install smplx`, "
    "and set hand.backend=mano with hand.mano_path=/path/to/MANO_RIGHT.pkl."
)


class ManoHand:
    """The official MANO right hand (778 vertices) with :class:`HandModel`'s call signature."""

    def __init__(self, model_path: str | Path, dtype: torch.dtype = torch.float32):
        path = Path(model_path).expanduser()
        if not path.is_file():
            raise MissingResourceError(f"MANO model file not found at {path}. {_HOW}")
        try:
            import smplx
        except ImportError as exc:
            raise MissingResourceError(f"the MANO backend needs the `smplx` package ({exc}). {_HOW}") from None
        try:
            self._mano = smplx.MANO(str(path), is_rhand=True, use_pca=False, flat_hand_mean=True).to(dtype)
        except ModuleNotFoundError as exc:  # the official pickle holds chumpy objects
            raise MissingResourceError(
                f"{path} needs `{exc.name}` to unpickle (the official file stores chumpy arrays, which do "
                "not import on Python 3.11): convert it to plain numpy arrays first. " + _HOW
            ) from None
        self.dtype = dtype

    def __call__(self, global_orient, pose, transl, shape=None, with_points: bool = True) -> HandOutput:
        batch = global_orient.shape[:-1]
        betas = torch.zeros((*batch, 10), dtype=self.dtype) if shape is None else shape
        out = self._mano(
            global_orient=global_orient.reshape(-1, 3),
            hand_pose=pose.reshape(-1, 45),
            transl=transl.reshape(-1, 3),
            betas=betas.reshape(-1, 10),
        )
        verts = out.vertices.reshape(*batch, -1, 3)
        joints = out.joints.reshape(*batch, -1, 3)[..., :16, :]
        tip_vertex = [744, 320, 443, 554, 671]  # fingertip vertices (thumb..little) of the MANO mesh
        keypoints = torch.cat([joints, verts[..., tip_vertex, :]], dim=-2)
        return HandOutput(joints=joints, keypoints=keypoints, points=verts, rotations=None)
