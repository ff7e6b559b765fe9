"""The hand fit's loss terms on constructed cases: each says what it should."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gen2real.config.schema import HandParseConfig
from gen2real.perception.hand_fit import HandFitter, _Frame

pytestmark = pytest.mark.smoke

K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])


def _setup():
    fitter = HandFitter(K, HandParseConfig(), seed=0, dtype=torch.float64)
    orient = torch.tensor([[np.pi, 0.0, 0.0]], dtype=torch.float64)  # palm toward the camera
    transl = torch.tensor([[-0.05, 0.0, 0.5]], dtype=torch.float64)
    local = fitter._rest_local.to(torch.float64)[None].clone()
    scale = torch.ones(1, dtype=torch.float64)
    with torch.no_grad():
        skin = fitter._posed(orient, transl, local, scale)[0].points[0].numpy()
    return fitter, (orient, transl, local, scale), skin


def _frame(skin: np.ndarray, surface=None) -> _Frame:
    full = np.ones((240, 320), bool)  # every pixel allowed: the silhouette says nothing here
    return _Frame(skin, full, full, K, torch.float64, surface)


def _plane(z: float, n: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """A square of surface samples at depth ``z``, its outward normal toward the camera."""
    g = np.stack(np.meshgrid(np.linspace(-0.2, 0.2, 20), np.linspace(-0.2, 0.2, 20)), -1).reshape(-1, 2)
    return np.c_[g, np.full(len(g), z)], np.tile([0.0, 0.0, -1.0], (len(g), 1))


def test_penetration_costs_only_the_skin_inside_the_object():
    fitter, params, skin = _setup()
    base = float(fitter._loss(_frame(skin), *params)[0][0])
    behind = float(fitter._loss(_frame(skin, _plane(skin[:, 2].max() + 0.01)), *params)[0][0])
    cut = float(fitter._loss(_frame(skin, _plane(float(np.median(skin[:, 2])))), *params)[0][0])
    assert abs(behind - base) < 1e-12  # the object's surface behind the whole hand: nothing inside it
    assert cut > base + 1e-5  # a surface through the hand: the skin beyond it is inside the object


def test_reverse_chamfer_ignores_skin_outside_the_image():
    """A hand entering the view: its skin past the image border cannot be observed, so the
    observed points alone (those inside the image) explain it fully."""
    fitter, params, _ = _setup()
    orient, transl, local, scale = params
    moved = (orient, transl - torch.tensor([[0.25, 0.0, 0.0]], dtype=torch.float64), local, scale)
    with torch.no_grad():
        skin2 = fitter._posed(*moved)[0].points[0].numpy()
    u2 = K[0, 0] * skin2[:, 0] / skin2[:, 2] + K[0, 2]
    assert 0.2 < (u2 < 0).mean() < 0.9  # part of the hand is past the left border
    seen = skin2[u2 >= 0]
    loss_seen = float(fitter._loss(_frame(seen), *moved)[0][0])
    assert loss_seen < 1e-6, loss_seen  # (were the skin past the border required, ~1e-4)
