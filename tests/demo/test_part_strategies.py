"""Strategies composed from computed parts (gen2real/demo/part_strategies.py): what an object
without a hand-written entry in configs/grasps.yaml gets."""

import numpy as np
import pytest

from gen2real.demo.language import GraspStrategy, StrategyBook
from gen2real.demo.part_strategies import cached_parts, computed_strategies


@pytest.fixture(scope="module")
def book():
    return StrategyBook()


# (object, its shape, its default strategy): the held-out sweep's objects, one of each kind
DEFAULTS = [
    ("002_master_chef_can", "upright", "body_power"),  # 0.102 m across: wrapped, as the mug's 0.092 m body
    ("004_sugar_box", "upright", "body_power"),
    ("006_mustard_bottle", "bottle", "body_power"),
    ("022_windex_bottle", "upright", "body_power"),
    ("024_bowl", "open", "body_power"),  # lower than wide, but high enough to wrap from the side
    ("029_plate", "open", "rim_pinch"),  # 0.027 m high: pinched at its rim
    ("040_large_marker", "long", "middle_pinch"),
    ("013_apple", "upright", "body_power"),
    ("077_rubiks_cube", "upright", "top_pinch"),  # 0.058 m high: too low to wrap from the side
    ("061_foam_brick", "upright", "top_pinch"),
    ("065-g_cups", "open", "body_power"),  # taller than a bowl
]


@pytest.mark.parametrize(("object_id", "shape", "default"), DEFAULTS)
def test_each_kind_of_object_gets_its_default(book, object_id, shape, default):
    assert cached_parts(object_id).shape == shape
    strategies = book.strategies(object_id)
    assert [s.name for s in strategies if s.default] == [default]
    assert all(s.part.computed == object_id for s in strategies)
    assert "bottom" not in {s.part.name for s in strategies}  # the table is under it


def test_approaches_follow_the_part():
    types = StrategyBook()._types
    for object_id in ("006_mustard_bottle", "024_bowl", "040_large_marker", "004_sugar_box"):
        for s in computed_strategies(object_id, types):
            a = np.asarray(s.approach)
            assert np.isclose(np.linalg.norm(a), 1.0)
            if s.part.name == "body":  # from the side, along the longest horizontal axis
                assert abs(a[2]) < 1e-9 and s.grasp_type == "power"
            else:  # from above, with the fingertips
                assert tuple(a) == (0.0, 0.0, -1.0) and s.grasp_type == "pinch"
    # the sugar box (0.049 x 0.094 m): the hand moves along its long side, closing across the thin one
    body = next(s for s in computed_strategies("004_sugar_box", types) if s.part.name == "body")
    pts = cached_parts("004_sugar_box").points
    ext = np.ptp(pts[:, :2], axis=0)
    assert abs(body.approach[int(np.argmax(ext))]) > 0.95


def test_a_body_resting_on_its_side_is_wrapped_from_above():
    """The Windex bottle rests on its side (its object frame is its scan turned onto its stable
    pose): a side approach along its longest horizontal axis would meet its base end-on, so its
    body is wrapped from above. A standing bottle's body is still approached from the side."""
    types = StrategyBook()._types
    assert abs(cached_parts("022_windex_bottle").up[2]) < 0.2  # its standing axis lies near level
    body = next(s for s in computed_strategies("022_windex_bottle", types) if s.part.name == "body")
    assert body.approach == (0.0, 0.0, -1.0) and body.grasp_type == "power" and body.default
    standing = next(s for s in computed_strategies("006_mustard_bottle", types) if s.part.name == "body")
    assert abs(standing.approach[2]) < 1e-9


def test_a_loop_handle_is_approached_from_its_side_towards_the_body():
    """The mug's computed handle (its hand-written entry left aside) is pinched moving from the
    handle towards the body, as its hand-written handle_pinch ([-1, 0, 0]) is."""
    handle = next(s for s in computed_strategies("025_mug", StrategyBook()._types) if s.part.name == "handle")
    assert handle.grasp_type == "pinch"
    assert float(np.dot(handle.approach, (-1.0, 0.0, 0.0))) > 0.9


def test_a_computed_part_is_its_geometrys_part_and_survives_the_manifest(book):
    parts = cached_parts("024_bowl")
    rim = next(s for s in book.strategies("024_bowl") if s.part.name == "rim")
    again = GraspStrategy.from_dict(rim.as_dict())
    assert again == rim and rim.as_dict()["part_computed"] == "024_bowl"
    inside = again.part.contains(parts.points)
    assert np.array_equal(inside, parts.labels == "rim")
    # off the surface, nothing is on the part; a hand-written box strategy keeps its manifest as before
    assert not again.part.contains(np.array([[0.0, 0.0, 1.0]])).any()
    assert "part_computed" not in book.choose("025_mug", None).as_dict()


def test_outer_only_keeps_a_cups_inner_wall_off_its_body(book):
    body = next(s for s in book.strategies("065-g_cups") if s.part.name == "body")
    parts = cached_parts("065-g_cups")
    assert body.part.outer_only
    on = body.part.surface_mask(parts.points, parts.normals)
    assert 0 < on.sum() < (parts.labels == "body").sum()  # the outside only
    centre = parts.points[parts.labels == "body"].mean(0)
    radial = parts.points[on, :2] - centre[:2]
    assert ((radial * parts.normals[on, :2]).sum(1) > 0).all()


def test_paper_objects_keep_their_hand_written_parts(book, catalog):
    for object_id in catalog.paper_objects:
        assert all(s.part.computed is None for s in book.strategies(object_id))
