"""Segmentation: an object touching a prop in the image comes apart from it along the colour edge."""

import numpy as np
import pytest

from gen2real.perception.segment import colour_pieces, segment_frame

pytestmark = pytest.mark.smoke

H, W = 60, 80
K = np.array([[100.0, 0.0, 40.0], [0.0, 100.0, 30.0], [0.0, 0.0, 1.0]])


def _scene():
    """A grey object shaded left to right (brightness 90 to 230) against a green prop, both 5 cm
    above a table 1 m below the camera: one above-table component of the two."""
    rgb = np.full((H, W, 3), 120, np.uint8)
    depth = np.full((H, W), 1.0, np.float32)
    grey = np.zeros((H, W), bool)
    grey[20:40, 15:45] = True
    green = np.zeros((H, W), bool)
    green[18:42, 45:60] = True
    shade = np.linspace(90, 230, W)[None, :].repeat(H, 0)
    rgb[grey] = np.stack([shade[grey]] * 3, axis=-1).astype(np.uint8)
    rgb[green] = (60, 130, 70)
    depth[grey | green] = 0.95
    return rgb, depth, grey, green


def test_a_component_of_an_object_and_a_prop_comes_apart_along_the_colour_edge():
    rgb, _, grey, green = _scene()
    pieces = colour_pieces(rgb, grey | green, min_pixels=30)
    assert len(pieces) == 2
    by_size = sorted(pieces, key=lambda p: -int(p.sum()))
    assert (by_size[0] & grey).sum() >= 0.95 * grey.sum() and (by_size[0] & green).sum() <= 0.1 * green.sum()
    assert (by_size[1] & green).sum() >= 0.95 * green.sum() and (by_size[1] & grey).sum() <= 0.1 * grey.sum()
    # shading on one surface is no edge: the grey object alone does not split
    assert colour_pieces(rgb, grey, min_pixels=30) == ()


def test_the_tracker_gets_the_pieces_as_candidates_and_a_followed_object_drops_the_prop():
    rgb, depth, grey, green = _scene()
    first = segment_frame(rgb, depth, K)
    merged = [c for c in first.candidates if (c & grey).any() and (c & green).any()]
    assert len(merged) == 1  # one component of both
    assert any((c & grey).sum() >= 0.75 * grey.sum() and (c & green).sum() <= 0.1 * green.sum()
               for c in first.candidates)  # fmt: skip
    # followed (the previous pose's silhouette over the grey object): the prop's piece is cut off
    prior = np.zeros_like(grey)
    prior[18:42, 13:47] = True
    followed = segment_frame(rgb, depth, K, object_prior=prior)
    assert (followed.object & grey).sum() >= 0.8 * grey.sum()
    assert (followed.object & green).sum() <= 0.1 * green.sum()
