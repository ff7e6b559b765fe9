"""Parts from geometry against the answer key: the six paper objects' hand-written boxes
(``configs/grasps.yaml``). The computed part of the same name covers at least 50 % of a box's
surface samples, and at most 20 % of them fall in another named part."""

import numpy as np
import pytest

from gen2real.demo.language import StrategyBook
from gen2real.objects import ObjectCatalog
from gen2real.objects.parts import SYNONYMS, compute_parts, object_parts

#: (object, hand-written part, computed part of that name), and the shape the object is read as
KEY = [
    ("025_mug", "handle", "handle", "open"),
    ("025_mug", "body", "body", "open"),
    ("035_power_drill", "handle", "handle", "upright"),
    ("035_power_drill", "top", "top", "upright"),
    ("005_tomato_soup_can", "top", "top", "upright"),
    ("021_bleach_cleanser", "body", "body", "bottle"),
    ("021_bleach_cleanser", "cap", "cap", "bottle"),
    ("003_cracker_box", "top", "top", "upright"),
    ("011_banana", "middle", "middle", "long"),
]


@pytest.fixture(scope="module")
def catalog():
    return ObjectCatalog()


@pytest.fixture(scope="module")
def computed(catalog):
    return {o: object_parts(o, catalog) for o in {k[0] for k in KEY}}


@pytest.mark.parametrize(("object_id", "key_part", "part", "shape"), KEY, ids=lambda x: str(x))
def test_computed_parts_match_the_hand_written_boxes(computed, object_id, key_part, part, shape):
    P = computed[object_id]
    assert P.shape == shape
    box = next(s.part for s in StrategyBook().strategies(object_id) if s.part.name == key_part)
    inside = box.surface_mask(P.points, P.normals)
    assert inside.sum() > 100
    labels = P.labels[inside]
    coverage = float((labels == part).mean())
    assert coverage >= 0.5, (coverage, dict(zip(*np.unique(labels, return_counts=True), strict=True)))
    assert 1.0 - coverage <= 0.2, dict(zip(*np.unique(labels, return_counts=True), strict=True))


def test_every_ycb_object_gets_named_parts_covering_its_surface(catalog):
    shapes = set()
    for object_id in catalog.ids:
        P = compute_parts(catalog.get(object_id).load_mesh(), catalog.get(object_id).upright, samples=1500)
        assert len(P.labels) == len(P.points) and set(P.names) <= set(SYNONYMS), object_id
        assert len(P.names) >= 2, (object_id, P.names)
        shapes.add(P.shape)
    assert shapes == {"long", "open", "bottle", "upright"}


def test_parts_answer_to_their_synonyms_and_locate_points(computed):
    P = computed["025_mug"]
    assert np.array_equal(P.mask("loop"), P.mask("handle")) and np.array_equal(P.mask("opening"), P.mask("rim"))
    with pytest.raises(KeyError, match="no part called 'cap'"):
        P.mask("cap")
    on = P.points[P.labels == "handle"][:5]
    assert P.contains("handle", on).all() and not P.contains("handle", P.points[P.labels == "bottom"][:5]).any()
    assert not P.contains("handle", np.array([[1.0, 1.0, 1.0]])).any()  # far from the surface
