"""Bodies of revolution (gen2real.objects.symmetry) and their rotation errors."""

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from gen2real.control.success import step_errors
from gen2real.objects.symmetry import axis_angle, body_axis, revolution_axis, spin_free


def _rz(deg):
    return Rotation.from_euler("z", deg, degrees=True).as_matrix()


def test_a_cylinder_is_a_body_of_revolution_a_box_or_a_handled_cup_is_not():
    cyl = trimesh.creation.cylinder(radius=0.04, height=0.1, sections=64)
    assert np.allclose(revolution_axis(cyl), [0, 0, 1])
    assert revolution_axis(trimesh.creation.box((0.09, 0.04, 0.17))) is None
    handle = trimesh.creation.box((0.02, 0.01, 0.06))
    handle.apply_translation((0.05, 0.0, 0.0))
    assert revolution_axis(trimesh.util.concatenate([cyl, handle])) is None
    # the axis asked is the one tested: a cylinder lying along x is no body of revolution about z
    lying = cyl.copy()
    lying.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0)))
    assert revolution_axis(lying) is None
    assert np.allclose(revolution_axis(lying, up=(1, 0, 0)), [1, 0, 0])


def test_a_marker_lying_down_is_a_body_of_revolution_about_its_long_axis():
    """body_axis: the upright axis first, else a principal axis with a moment of its own."""
    marker = trimesh.creation.cylinder(radius=0.009, height=0.12, sections=64)
    marker.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0)))  # its axis along y
    assert revolution_axis(marker) is None
    assert abs(body_axis(marker) @ [0, 1, 0]) > 0.999
    standing = trimesh.creation.cylinder(radius=0.04, height=0.1, sections=64)
    assert np.allclose(body_axis(standing), [0, 0, 1])  # the upright axis, when it is one
    clip = trimesh.creation.box((0.004, 0.03, 0.02))
    clip.apply_translation((0.0, 0.04, 0.015))
    assert body_axis(trimesh.util.concatenate([marker, clip])) is None  # a pen's clip breaks it
    assert body_axis(trimesh.creation.box((0.09, 0.04, 0.17))) is None
    assert body_axis(trimesh.creation.box((0.05, 0.05, 0.05))) is None  # three equal moments: no axis of its own


def test_spin_free_keeps_the_axis_and_drops_the_spin():
    axis = np.array([0.0, 0.0, 1.0])
    R0 = _rz(20.0)
    tilt = Rotation.from_euler("x", 12.0, degrees=True).as_matrix()
    R = np.stack([_rz(60.0), tilt @ _rz(-35.0), tilt @ R0])
    out = spin_free(R, R0, axis)
    assert np.allclose(out[0], R0, atol=1e-9)  # a pure spin is gone
    for k in range(3):
        assert np.allclose(out[k] @ axis, R[k] @ axis, atol=1e-9)  # the axis stays where it was
    assert np.allclose(out[1], out[2], atol=1e-9)  # the same tilt, whatever the spin
    assert np.degrees(axis_angle(R[0], R0, axis)) < 1e-6
    assert abs(np.degrees(axis_angle(R[1], R0, axis)) - 12.0) < 1e-6


def test_a_spun_body_of_revolution_meets_the_rotation_criterion_a_spun_box_does_not():
    T, T_ref = np.eye(4), np.eye(4)
    T_ref[:3, :3] = _rz(45.0)
    z = np.zeros((2, 3))
    assert step_errors(T, T_ref, z, z, z, z).rotation_deg > 44.0
    assert step_errors(T, T_ref, z, z, z, z, axis=(0.0, 0.0, 1.0)).rotation_deg < 1e-6
