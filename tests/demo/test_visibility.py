"""The demonstrator keeps its hand in view: a body wrapped from the side may be approached in
either sense, and the video shows the one whose hand the camera sees more of at the grasp."""

import numpy as np
import pytest

from gen2real.config import load_config
from gen2real.demo.language import GraspStrategy, StrategyBook
from gen2real.demo.synthetic import hand_visibility, make_demonstration, plan_demonstration
from gen2real.scene import make_scene
from gen2real.sim import ObjectBody


@pytest.fixture(scope="module")
def sugar(catalog, quick_config):
    from gen2real.objects.collision import build_collision_asset

    info = catalog.get("004_sugar_box")
    record, _ = build_collision_asset(info, quick_config.collision)
    mesh = info.load_mesh()
    scene = make_scene(ObjectBody((mesh.vertices, mesh.faces), record.parts, record.mass), quick_config.scene, 0,
                       object_id=info.object_id, object_name=info.name, collision_asset_id="0" * 64,
                       source_mesh_sha256=info.mesh_sha256).record  # fmt: skip
    return mesh, record, scene


def _across(T_world_camera: np.ndarray, T_world_object: np.ndarray) -> np.ndarray:
    """The camera turned half a turn about the vertical through the object: it films the other side."""
    R = np.diag([-1.0, -1.0, 1.0])
    c = T_world_object[:3, 3] * np.array([1.0, 1.0, 0.0])
    T = T_world_camera.copy()
    T[:3, :3] = R @ T_world_camera[:3, :3]
    T[:3, 3] = R @ (T_world_camera[:3, 3] - c) + c
    return T


def test_only_a_body_from_the_side_may_be_approached_in_either_sense():
    book = StrategyBook()
    sides = {s.name: s.either_sense for s in book.strategies("004_sugar_box")}
    assert sides == {"body_power": True, "top_pinch": False}
    assert not any(s.either_sense for s in book.strategies("025_mug"))  # hand-written: their sense was chosen
    above = book.choose("022_windex_bottle", "grab the windex bottle from above")
    assert above.approach == (0.0, 0.0, -1.0) and not above.either_sense  # "from above" names its sense
    cube = book.choose("077_rubiks_cube", "pick up the cube from the side")
    assert cube.approach == (0.0, -1.0, 0.0) and cube.either_sense  # "from the side" names no sense
    assert GraspStrategy.from_dict(cube.as_dict()) == cube
    assert "either_sense" not in book.choose("025_mug", None).as_dict()  # an old strategy's key is unchanged


def test_the_demonstrator_films_the_sense_it_sees_and_says_so(sugar):
    mesh, record, scene = sugar
    cfg = load_config("quick", ["video.visible_sense=true"])
    strategy = StrategyBook().choose("004_sugar_box", None)
    assert strategy.either_sense
    cam = scene.T_world_camera[:3, 3]
    seen = []
    for approach in (strategy.approach, tuple(-a for a in strategy.approach)):
        from dataclasses import replace

        motion, _ = plan_demonstration(replace(strategy, approach=approach), (mesh.vertices, mesh.faces),
                                       record.parts, scene.T_world_object, cfg.video, 0)  # fmt: skip
        seen.append(hand_visibility(motion, (mesh.vertices, mesh.faces), scene.T_world_object, cam,
                                    cfg.video.hand_points))  # fmt: skip
    assert abs(seen[0] - seen[1]) > 0.2  # one sense hides much of the hand behind the box
    worlds = []
    for T_cam in (scene.T_world_camera, _across(scene.T_world_camera, scene.T_world_object)):
        demo = make_demonstration(strategy, (mesh.vertices, mesh.faces), record.parts, scene.T_world_object, T_cam,
                                  cfg.scene, cfg.video, 0)  # fmt: skip
        m = demo.metrics
        assert m["hand_visible_at_grasp"] >= m["hand_visible_at_grasp_other_sense"]
        approach = np.asarray(demo.grasp.strategy.approach)
        worlds.append(scene.T_world_object[:3, :3] @ approach)
    assert float(worlds[0] @ worlds[1]) < -0.9  # filmed from the other side, the hand comes from the other side
    plain = make_demonstration(strategy, (mesh.vertices, mesh.faces), record.parts, scene.T_world_object,
                               scene.T_world_camera, cfg.scene, load_config("quick").video, 0)  # fmt: skip
    assert plain.grasp.strategy.approach == strategy.approach and "approach_sense_flipped" not in plain.metrics
