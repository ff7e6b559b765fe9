"""A centre-of-mass offset kept inside a body's support (gen2real.geometry.support)."""

import numpy as np
import pytest

from gen2real.geometry.support import supported_offset

pytestmark = pytest.mark.smoke

SQUARE = np.array([[-0.03, -0.03], [0.03, -0.03], [0.03, 0.03], [-0.03, 0.03]])


def test_on_a_face_an_offset_inside_is_kept_and_one_past_its_edge_stops_short_of_it():
    assert np.allclose(supported_offset(SQUARE, np.zeros(2), np.array([0.01, -0.02]), 0.001), [0.01, -0.02])
    out = supported_offset(SQUARE, np.zeros(2), np.array([0.05, 0.0]), 0.001)
    assert np.allclose(out, [0.029, 0.0])  # along its own direction, to 1 mm inside the edge
    out = supported_offset(SQUARE, np.array([0.02, 0.0]), np.array([0.02, 0.02]), 0.001)
    assert np.allclose(out, [0.009, 0.009])


def test_on_a_line_of_contacts_only_the_part_along_it_is_kept_within_its_ends():
    line = np.array([[-0.05, 0.0], [-0.02, 0.0002], [0.01, -0.0001], [0.05, 0.0]])  # a cylinder on its side
    out = supported_offset(line, np.zeros(2), np.array([0.004, 0.003]), 0.001)
    assert np.isclose(out[1], 0.0, atol=5e-6) and np.isclose(out[0], 0.004, atol=5e-5)
    out = supported_offset(line, np.zeros(2), np.array([0.08, 0.0]), 0.001)
    assert np.isclose(out[0], 0.049, atol=1e-4)  # to 1 mm inside its end
    two = np.array([[0.0, -0.04], [0.0, 0.04]])
    assert np.allclose(supported_offset(two, np.zeros(2), np.array([0.002, 0.01]), 0.001), [0.0, 0.01])


def test_a_body_not_resting_on_its_support_or_on_nothing():
    assert np.allclose(supported_offset(SQUARE, np.array([0.05, 0.0]), np.array([0.001, 0.0]), 0.001), 0.0)
    assert np.allclose(supported_offset(SQUARE[:1], np.zeros(2), np.array([0.001, 0.0]), 0.001), 0.0)
    assert np.allclose(supported_offset(np.zeros((0, 2)), np.zeros(2), np.array([0.003, 0.0]), 0.001), [0.003, 0.0])
