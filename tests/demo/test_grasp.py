"""Human grasp synthesis on the paper's six objects and for language-chosen parts."""

import numpy as np
import pytest
import torch
import trimesh

from gen2real.demo.grasp import synthesize_grasp
from gen2real.demo.language import StrategyBook
from gen2real.objects.collision import build_collision_asset

PAPER = [
    "005_tomato_soup_can",
    "035_power_drill",
    "021_bleach_cleanser",
    "003_cracker_box",
    "011_banana",
    "025_mug",
]


@pytest.fixture(scope="module")
def assets(catalog, quick_config):
    cache = {}

    def get(object_id):
        if object_id not in cache:
            info = catalog.get(object_id)
            record, _ = build_collision_asset(info, quick_config.collision)
            mesh = info.load_mesh()
            p, fi = trimesh.sample.sample_surface(mesh, 6000, seed=0)
            cache[object_id] = (record, (p, mesh.face_normals[fi]))
        return cache[object_id]

    return get


@pytest.mark.slow
@pytest.mark.parametrize("object_id", PAPER)
def test_every_paper_object_gets_a_grasp(assets, object_id):
    record, surface = assets(object_id)
    strategy = StrategyBook().choose(object_id, None)
    g = synthesize_grasp(strategy, record.parts, surface, table_height=0.0, seed=0)
    assert g.metrics["penetration_mm"] < 5.0
    assert g.metrics["tips_in_contact"] >= 3
    assert g.metrics["below_table_mm"] < 3.0
    assert np.isfinite(g.pose).all() and np.isfinite(g.transl).all()


@pytest.mark.slow
@pytest.mark.parametrize(
    ("object_id", "instruction", "part"),
    [
        ("025_mug", "pick up the mug by its handle", "handle"),
        ("025_mug", "grasp the mug around its body", "body"),
        ("035_power_drill", "pick up the drill by its handle", "handle"),
        ("035_power_drill", "grasp the drill from the top", "top"),
    ],
)
def test_instructions_put_the_fingertips_on_their_part(assets, object_id, instruction, part):
    record, surface = assets(object_id)
    strategy = StrategyBook().choose(object_id, instruction)
    assert strategy.part.name == part
    g = synthesize_grasp(strategy, record.parts, surface, table_height=0.0, seed=1)
    assert g.metrics["tips_on_part"] / g.metrics["tips_in_contact"] > 0.5  # most contacts on the part


@pytest.mark.slow
def test_grasps_are_stable_across_seeds(assets):
    record, surface = assets("025_mug")
    strategy = StrategyBook().choose("025_mug", "pick up the mug by its handle")
    from scipy.spatial.transform import Rotation

    for seed in (0, 1, 2):  # every seed: the same part, the palm facing along the approach
        g = synthesize_grasp(strategy, record.parts, surface, table_height=0.0, seed=seed)
        assert g.metrics["tips_on_part"] >= 3
        palm_normal = Rotation.from_rotvec(g.global_orient).as_matrix() @ np.array([0.0, 0.0, -1.0])
        assert palm_normal @ np.asarray(strategy.approach) > np.cos(np.deg2rad(45))


def _all_ids():
    from gen2real.objects import ObjectCatalog

    return ObjectCatalog().ids


@pytest.mark.slow
@pytest.mark.parametrize("object_id", _all_ids())
def test_every_ycb_object_gets_a_grasp_or_a_clear_error(catalog, object_id):
    """Any YCB id: its default strategy yields an acceptable grasp, or GraspSynthesisError saying why."""
    from gen2real.config import load_config
    from gen2real.config.schema import GraspConfig
    from gen2real.demo.grasp import GraspSynthesisError

    cfg = load_config("quick", ["collision.method=convex_hull"])
    info = catalog.get(object_id)
    record, _ = build_collision_asset(info, cfg.collision)
    mesh = info.load_mesh()
    p, fi = trimesh.sample.sample_surface(mesh, 3000, seed=0)
    strategy = StrategyBook().choose(object_id, None, info.name)
    table = float(mesh.bounds[0, 2])  # upright on the table: the plane through the lowest point
    try:
        g = synthesize_grasp(strategy, record.parts, (p, mesh.face_normals[fi]), table_height=table, seed=0,
                             cfg=GraspConfig(restarts=6, iterations=120, max_part_points=400))  # fmt: skip
    except GraspSynthesisError as exc:
        assert object_id in str(exc) and "restarts" in str(exc)
        return
    assert g.metrics["penetration_mm"] < 5.0 and g.metrics["tips_in_contact"] >= 3


@pytest.mark.parametrize("object_id", ["004_sugar_box", "006_mustard_bottle"])
def test_a_side_power_grasp_can_be_kept_level(assets, object_id):
    """With ``grasp.side_level_deg`` the open fingers of a power grasp from the side stay within
    that angle of level: the hand wraps the standing body instead of reaching along it."""
    from scipy.spatial.transform import Rotation

    from gen2real.config.schema import GraspConfig

    record, surface = assets(object_id)
    strategy = StrategyBook().choose(object_id, None)
    assert strategy.grasp_type == "power" and abs(strategy.approach[2]) < 0.5 and strategy.level_wrap
    cfg = GraspConfig(restarts=6, iterations=150, max_part_points=400, side_level_deg=20.0)
    g = synthesize_grasp(strategy, record.parts, surface, table_height=float(surface[0][:, 2].min()), seed=0, cfg=cfg)
    fingers = Rotation.from_rotvec(g.global_orient).as_matrix()[:, 0]
    assert np.degrees(np.arcsin(abs(fingers[2]))) < 20.0 + 5.0
    assert g.metrics["tips_in_contact"] >= 3 and g.metrics["penetration_mm"] < 5.0


def test_a_tall_body_is_wrapped_at_its_middle(assets):
    """A level wrap of a body taller than wide (the sugar box, 0.176 m high) keeps the
    fingertips' grip from below the object's middle height: held low, it tipped over in the hand
    (ground-truth replay 66 %, 98 % at its middle). A low body (the apple) is not held to it."""
    from gen2real.config.schema import GraspConfig
    from gen2real.demo.grasp import TALL_RATIO, _pad_points
    from gen2real.hand import HandModel

    record, surface = assets("004_sugar_box")
    pts = surface[0]
    ext = np.ptp(pts, axis=0)
    assert ext[2] >= TALL_RATIO * ext[:2].max()
    strategy = StrategyBook().choose("004_sugar_box", None)
    cfg = GraspConfig(restarts=6, iterations=150, max_part_points=400, side_level_deg=20.0)
    hand = HandModel()
    pads = _pad_points(hand)
    for seed in (1, 5):  # held 13 and 17 mm below it before
        g = synthesize_grasp(strategy, record.parts, surface, table_height=float(pts[:, 2].min()), seed=seed, cfg=cfg)
        t = [torch.as_tensor(a, dtype=hand.dtype)[None] for a in (g.global_orient, g.pose, g.transl)]
        P = hand(*t).points[0].numpy()
        grip = np.mean([P[pads[f].numpy(), 2].mean() for f in strategy.fingers])
        assert grip > pts[:, 2].mean() - 0.011
        assert g.metrics["tips_in_contact"] >= 3 and g.metrics["penetration_mm"] < 5.0
    ext = np.ptp(assets("013_apple")[1][0], axis=0)
    assert ext[2] < TALL_RATIO * ext[:2].max()


def test_only_computed_strategies_wrap_level():
    """The paper objects' hand-written strategies keep the grasps they were measured with; every
    computed one the hand spans asks for level fingers, and the flag round-trips."""
    from gen2real.demo.language import GraspStrategy

    book = StrategyBook()
    for object_id in PAPER:
        assert not any(s.level_wrap for s in book.strategies(object_id))
    computed = book.choose("006_mustard_bottle", None)
    assert computed.level_wrap and GraspStrategy.from_dict(computed.as_dict()) == computed
    # a bowl (0.161 m across) is wider than the hand spans: held by its wall, the fingers over the rim
    assert not book.choose("024_bowl", None).level_wrap and book.choose("065-g_cups", None).level_wrap
    assert "level_wrap" not in book.choose("025_mug", None).as_dict()
