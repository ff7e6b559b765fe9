"""Language → grasp strategy: paraphrases agree, unfit instructions fail clearly."""

import pytest

from gen2real.demo.language import StrategyBook, StrategyError

PARAPHRASES = {
    ("025_mug", "handle_pinch"): [
        "pick up the mug by its handle",
        "grab the mug's handle",
        "lift the cup holding it at the handle",
        "Hold the mug by the handle, please.",
    ],
    ("025_mug", "body_power"): [
        "grasp the mug around its body",
        "wrap your hand around the mug",
        "hold the mug by its side",
        "grab the body of the cup firmly",
    ],
    ("035_power_drill", "handle_power"): [
        "pick up the drill by its handle",
        "grab the power drill's grip",
        "hold the drill at the handle like a pistol",
    ],
    ("035_power_drill", "top_pinch"): [
        "grasp the drill from the top",
        "pick the drill up by its top",
        "grab the upper part of the drill",
    ],
}


@pytest.fixture(scope="module")
def book():
    return StrategyBook()


@pytest.mark.parametrize(("key", "phrases"), PARAPHRASES.items(), ids=lambda x: str(x))
def test_paraphrases_map_to_the_same_strategy(book, key, phrases):
    object_id, expected = key
    for phrase in phrases:
        assert book.choose(object_id, phrase).name == expected, phrase


def test_the_two_instructions_differ(book):
    a = book.choose("025_mug", "pick up the mug by its handle")
    b = book.choose("025_mug", "grasp the mug around its body")
    assert a.part.name == "handle" and b.part.name == "body" and a.approach != b.approach


def test_a_plain_pick_takes_the_default(book):
    assert book.choose("025_mug", "pick up the mug").name == "body_power"
    assert book.choose("025_mug", None).name == "body_power"
    assert book.choose("077_rubiks_cube", "pick up the cube").name == "top_pinch"


def test_an_unfit_instruction_lists_the_strategies(book):
    with pytest.raises(StrategyError, match=r"fits no grasp strategy of 025_mug.*handle_pinch.*body_power"):
        book.choose("025_mug", "open the fridge door")


def test_every_ycb_object_has_strategies(book, catalog):
    for object_id in catalog.ids:
        strategies = book.strategies(object_id)
        assert strategies and sum(s.default for s in strategies) == 1
        assert all(len(s.fingers) >= 3 for s in strategies)
