"""Grasp closure of the anchor (gen2real.control.anchor) on a synthetic can."""

import json
from dataclasses import replace

import numpy as np
import pytest

from gen2real.config.schema import RandomizeConfig
from gen2real.control import with_closure
from gen2real.control.env import GraspEnv
from gen2real.control.synthetic import box_task, can_task


def _replay(task, cfg):
    """A replay in the nominal world (no calibration error), where the closure is computed."""
    nominal = {"terminate_on_failure": False, "randomize": RandomizeConfig.none()}
    env = GraspEnv(task, cfg.model_copy(update=nominal), mode="replay")
    env.reset(options={"motion": (0.0, 0.0, 0.0)})
    while True:
        _, _, term, trunc, info = env.step(np.zeros(env.action_space.shape))
        if term or trunc:
            return info["trial"], env.state()["T_object"]


@pytest.fixture(scope="module")
def can(control_cfg):
    return can_task(control_cfg)


@pytest.fixture(scope="module")
def closed(can, control_cfg):
    """The can's anchor closed (its grasp search is most of a minute: computed once)."""
    return with_closure(can, control_cfg)


def test_closure_turns_a_non_grasping_anchor_into_a_lift(can, closed, control_cfg):
    raw, T_raw = _replay(can, control_cfg)
    assert not raw["success"] and T_raw[2, 3] < 0.06  # the open hand leaves the can on the table
    rep = closed.closure
    assert rep is not None and sum(rep["contact"][a] for a in ("index", "middle", "ring", "pinky")) >= 3
    trial, T = _replay(closed, control_cfg)
    assert trial["success"], trial
    assert T[2, 3] > 0.05 + 0.07  # lifted most of the reference's 10 cm


def test_closure_shape_of_the_anchor(can, closed, control_cfg):
    ref, new, k_g = can.reference, closed.reference, closed.closure["grasp_step"]
    cfg = control_cfg.anchor
    k_s = closed.closure["window_step"]
    assert k_g - round(cfg.window_max_seconds / ref.dt) <= k_s <= k_g - round(cfg.close_seconds / ref.dt)
    # before the closing window: the retargeted anchor itself
    assert np.allclose(new.actuated[:k_s], ref.actuated[:k_s])
    assert np.allclose(new.T_world_wrist[:k_s], ref.T_world_wrist[:k_s])
    # the open hand moves in along a line from its stand-off (pregrasp_m) to the grasp, then stays
    n_c, n_b = round(0.5 * cfg.close_seconds / ref.dt), round(0.25 * cfg.close_seconds / ref.dt)
    k_m, k_a = k_g - n_c, k_g - n_c - n_b
    path = new.T_world_wrist[k_a : k_m + 1, :3, 3]
    assert abs(np.linalg.norm(path[-1] - path[0]) - cfg.pregrasp_m) < 1e-6
    d = (path[-1] - path[0]) / cfg.pregrasp_m
    assert np.allclose(np.cross(path - path[0], d), 0.0, atol=1e-9)
    assert np.allclose(new.T_world_wrist[k_m : k_g + 1], new.T_world_wrist[k_g], atol=1e-12)
    # every closing finger reaches its first-contact value at the same frame (touch_fraction)
    idx = {a: i for i, a in enumerate(can.robot.actuators)}
    touch = closed.closure["touch_rad"]
    shares = np.stack([(new.actuated[k_m : k_g + 1, idx[a]] - new.actuated[k_m, idx[a]])
                       / (touch[a] - new.actuated[k_m, idx[a]]) for a in touch
                       if abs(touch[a] - new.actuated[k_m, idx[a]]) > 0.05])  # fmt: skip
    early = shares[:, shares.max(0) <= 1.0 + 1e-3]
    assert early.shape[1] >= 2 and np.allclose(early, early[0], atol=0.01)
    # fingers closed past the open anchor and within the actuated range; held from the grasp on
    fingers = slice(2, 6)
    assert np.all(new.actuated[k_g, fingers] > ref.actuated[k_g, fingers] + 0.3)
    assert np.all(new.actuated[k_g:] == new.actuated[k_g]) and np.all(new.actuated <= 1.47 + 1e-9)
    # the wrist rides rigidly with the object reference once the carry correction is in
    n_c = round(cfg.carry_seconds / ref.dt)
    rel = np.linalg.inv(new.T_world_object[k_g + n_c :]) @ new.T_world_wrist[k_g + n_c :]
    assert np.allclose(rel, rel[0], atol=1e-9)
    # couplings hold in the closed anchor's joints
    robot = can.robot
    for c in robot.couplings:
        f, s = robot.joints.index(c.follower), robot.joints.index(c.source)
        assert np.allclose(new.joints[:, f], c.multiplier * new.joints[:, s] + c.offset)


def test_closure_off_or_no_lift_leaves_the_anchor(can, control_cfg):
    off = with_closure(
        can, control_cfg.model_copy(update={"anchor": control_cfg.anchor.model_copy(update={"closure": False})})
    )
    assert off is can
    push = box_task(control_cfg, kind="push")  # the reference slides, never lifts
    same = with_closure(push, control_cfg)
    assert same.closure is None and np.array_equal(same.reference.actuated, push.reference.actuated)


def _with_search(cfg, n):
    return cfg.model_copy(update={"anchor": cfg.anchor.model_copy(update={"search_candidates": n})})


def test_carry_brings_the_grasped_object_onto_a_drifted_reference(control_cfg):
    """A reference offset 1.5 cm sideways from where the can rests (a generated video's drift):
    the carry correction takes most of that offset out of the lifted can's error."""
    can = can_task(control_cfg)
    ref = can.reference
    drift = ref.T_world_object.copy()
    drift[:, 1, 3] += 0.015
    task = replace(can, reference=replace(ref, T_world_object=drift))
    off = control_cfg.anchor.model_copy(update={"carry_to_reference": False, "search_candidates": 0})
    carried, T_c = _replay(with_closure(task, _with_search(control_cfg, 0)), control_cfg)
    kept, T_k = _replay(with_closure(task, control_cfg.model_copy(update={"anchor": off})), control_cfg)
    err_c = np.linalg.norm(T_c[:3, 3] - drift[-1, :3, 3])
    err_k = np.linalg.norm(T_k[:3, 3] - drift[-1, :3, 3])
    assert T_c[2, 3] > 0.12 and T_k[2, 3] > 0.12  # both lift it
    assert err_k - err_c > 0.008, (err_c, err_k)  # of the 15 mm drift, over 8 mm corrected
    assert carried["max_translation_m"] < kept["max_translation_m"]


def test_lift_test_search_finds_a_grasp_where_the_nominal_one_drops(control_cfg):
    """The hand raised to the can's rim: the nominal closure cannot hold it; among 16 perturbed
    grasps the lift test finds one that lifts it, and reports what it chose."""
    rim = can_task(control_cfg, raise_wrist=0.085)
    nominal, T_n = _replay(with_closure(rim, _with_search(control_cfg, 0)), control_cfg)
    searched_task = with_closure(rim, _with_search(control_cfg, 16))
    searched, T_s = _replay(searched_task, control_cfg)
    assert not nominal["success"] and T_n[2, 3] < 0.06
    assert searched["success"] and T_s[2, 3] > 0.12, searched
    rep = searched_task.closure["search"]
    # the retargeted wrist's 16 perturbations and, where it does not face the can, the aimed wrist and its 16
    assert rep["candidates"] == 1 + 16 + 17 * (rep["families"] - 1) and rep["chosen"] > 0
    assert rep["nominal_height_error_mm"] > 50.0 > 20.0 > rep["chosen_height_error_mm"]


def test_lift_test_keeps_a_nominal_grasp_that_already_holds(can, control_cfg):
    closed = with_closure(can, _with_search(control_cfg, 16))
    rep = closed.closure["search"]
    assert rep["chosen"] == 0 and rep["offset_along_fingers_mm"] == 0.0 and rep["roll_deg"] == 0.0
    plain = with_closure(can, _with_search(control_cfg, 0))
    assert "search" not in plain.closure
    assert np.allclose(closed.reference.T_world_wrist, plain.reference.T_world_wrist)


def test_robustness_trials_keep_the_grasp_that_survives_the_calibration_error(control_cfg):
    """The hand 7 cm up the can: the nominal grasp holds at the nominal pose, so the lift test
    keeps it, but with the base's 3 mm / 0.3° calibration error it drops about a third of the
    time. The robustness trials keep a perturbed grasp instead, and on fresh trials (the
    evaluation's seeds, not the search's) it succeeds clearly more often."""
    from gen2real.control.evaluate import run_trials

    cfg = _with_search(control_cfg, 16)
    cfg = cfg.model_copy(update={"anchor": cfg.anchor.model_copy(update={"search_trials": 16, "search_shortlist": 12})})
    assert cfg.randomize.base_error_m == 0.003
    task = can_task(cfg, raise_wrist=0.07)
    robust = with_closure(task, cfg)
    lift = with_closure(task, cfg.model_copy(update={"anchor": cfg.anchor.model_copy(update={"search_trials": 0})}))
    rep = robust.closure["search"]["robustness"]
    assert rep["lift_choice"] == 0 == lift.closure["search"]["chosen"]
    assert robust.closure["search"]["chosen"] > 0
    assert rep["chosen_success"] > rep["lift_choice_success"] == rep["nominal_success"]
    assert "robustness" not in lift.closure["search"]
    fresh = {name: run_trials(t, cfg, "replay", None, 48, 100_000, 1)["success"].mean()
             for name, t in (("robust", robust), ("lift", lift))}  # fmt: skip
    assert fresh["robust"] >= fresh["lift"] + 0.15, fresh


def test_the_search_keeps_the_grasp_whose_fingertips_are_on_the_asked_part(control_cfg):
    """Asked for the can's upper part (its top 35 mm), the search trades at most
    ``search_part_slack`` of its robustness trials for the grasp with the most fingertip contacts
    there; on fresh trials its fingertips are on that part clearly more often than with the grasp
    the search keeps when no part is asked, and it still lifts the can."""
    from gen2real.control.evaluate import run_trials
    from gen2real.demo.language import PartRegion

    cfg = _with_search(control_cfg, 16)
    cfg = cfg.model_copy(update={"anchor": cfg.anchor.model_copy(update={"search_trials": 16, "search_shortlist": 12})})
    upper = PartRegion("upper", box_min=(-1.0, -1.0, 0.015), box_max=(1.0, 1.0, 1.0))
    task = can_task(cfg)
    aware = with_closure(replace(task, part=upper), cfg)
    blind = with_closure(task, cfg)
    rep = aware.closure["search"]["robustness"]
    json.dumps(aware.closure)  # it goes into the Policy's and EvalReport's manifests as it is
    assert "chosen_contact_on_part" not in blind.closure["search"]["robustness"]
    assert rep["chosen_contact_on_part"] > rep["lift_choice_contact_on_part"], rep
    assert rep["chosen_success"] >= rep["lift_choice_success"] - cfg.anchor.search_part_slack - 1e-9, rep
    fresh = {name: run_trials(replace(t, part=upper), cfg, "replay", None, 32, 100_000, 1)
             for name, t in (("aware", aware), ("blind", blind))}  # fmt: skip
    share = {n: df["tip_contacts_on_part"].sum() / df["tip_contacts"].sum() for n, df in fresh.items()}
    assert share["aware"] >= share["blind"] + 0.15, share
    assert fresh["aware"]["success"].mean() >= 0.75, fresh["aware"]["success"].mean()


def test_pinches_of_a_part_close_the_thumb_and_index_on_it_from_clear_of_it(control_cfg):
    """The pinch family's wrists (kinematics only): aimed at the can's top 10 mm, the opened
    hand clears the can and the table, and closing the thumb and index touches the can with both,
    inside the part."""
    from gen2real.control.anchor import PINCH_MIN_GAP_M, _Closer, _Geometry, _part_surface
    from gen2real.demo.language import PartRegion

    rim = PartRegion("rim", box_min=(-1.0, -1.0, 0.04), box_max=(1.0, 1.0, 1.0))  # the can spans z = ±0.05
    task = replace(can_task(control_cfg), part=rim)
    env = GraspEnv(task, control_cfg, mode="replay")
    geo = _Geometry(env)
    T_o = task.T_world_object0
    closer = _Closer(env, geo, task.reference.actuated[0], task.robot, control_cfg.anchor, T_o)
    assert closer.pinch_fingers == ["thumb_pitch", "index"]
    pts, normals = _part_surface(env, T_o)
    assert len(pts) > 100 and rim.contains((pts - T_o[:3, 3]) @ T_o[:3, :3]).all()
    cands = closer.pinches(pts, normals, 8, rim)
    assert len(cands) >= 4, len(cands)
    sites = env.gm.tip_sites[:2]
    for grasp in cands:
        T, shape = grasp.T_wrist, grasp.shape
        geo.pose(T, closer.full(shape), T_o)
        assert geo.distance(geo.hand, geo.obj) > 0.0 and geo.distance(geo.hand, geo.table) > 0.0
        assert np.linalg.norm(np.subtract(*geo.d.site_xpos[sites])) >= PINCH_MIN_GAP_M
        away = (grasp.T_pre[:3, 3] - T[:3, 3]) / control_cfg.anchor.pregrasp_m
        assert all(grasp.touched.values()), grasp.touched
        geo.pose(T, closer.full(grasp.reach), T_o)
        tips = (geo.d.site_xpos[sites] - T_o[:3, 3]) @ T_o[:3, :3]
        assert (tips[:, 2] > 0.025).all(), tips  # at the top of the 10 cm can, not down its side
        for f in closer.pinch_fingers:  # each finger touches the can inside the part
            touch = (geo.touch_point(geo.finger[f], geo.obj) - T_o[:3, 3]) @ T_o[:3, :3]
            assert rim.contains(touch[None])[0], (f, touch)
        assert np.isclose(np.linalg.norm(away), 1.0)  # the stand-off pregrasp_m out along a unit normal


def test_a_lying_markers_pinch_descends_onto_it_with_its_pads_at_the_table(control_cfg):
    """An 18 mm cylinder lying on the table (the YCB marker's girth), pinched at its middle: no
    pinch clears the table with the wrist held, so none is found without ``pinch_descent_m``;
    with it the pinches' wrists descend as the thumb and index close (never up, to the grasp
    at the touch, within the limit), the rest of the hand clears the table all the way, the two
    fingers reach at most PINCH_TABLE_PRESS_M into it, and both touch the middle."""
    import trimesh
    from scipy.spatial.transform import Rotation

    from gen2real.control.anchor import (
        DESCENT_SAMPLES,
        PINCH_TABLE_PRESS_M,
        _Closer,
        _Geometry,
        _part_surface,
        _trajectory,
        _window,
    )
    from gen2real.demo.language import PartRegion
    from gen2real.sim import ObjectBody

    cyl = trimesh.creation.cylinder(radius=0.009, height=0.12, sections=24)
    cyl.apply_transform(np.block([[Rotation.from_euler("y", 90, degrees=True).as_matrix(), np.zeros((3, 1))],
                                  [np.zeros((1, 3)), np.ones((1, 1))]]))  # fmt: skip
    T_o = np.eye(4)
    T_o[2, 3] = 0.009
    middle = PartRegion("middle", box_min=(-0.03, -1.0, -1.0), box_max=(0.03, 1.0, 1.0))
    task = replace(can_task(control_cfg), obj=ObjectBody((cyl.vertices, cyl.faces), ((cyl.vertices, cyl.faces),),
                   0.016), T_world_object0=T_o, part=middle, grasp_type="pinch")  # fmt: skip
    env = GraspEnv(task, control_cfg, mode="replay")
    geo = _Geometry(env)
    surface = _part_surface(env, T_o)
    held = control_cfg.anchor.model_copy(update={"pinch_descent_m": 0.0})
    closer = _Closer(env, geo, task.reference.actuated[0], task.robot, held, T_o)
    assert closer.pinches(*surface, 16, middle) == []
    cfg = control_cfg.anchor
    closer = _Closer(env, geo, task.reference.actuated[0], task.robot, cfg, T_o)
    cands = closer.pinches(*surface, 16, middle)
    assert len(cands) >= 3, len(cands)
    pinching = sorted({g for f in closer.pinch_fingers for g in geo.finger[f]})
    rest = [g for g in geo.hand if g not in pinching]
    for grasp in cands:
        h = grasp.descent
        assert h is not None and len(h) == DESCENT_SAMPLES
        assert (np.diff(h) <= 1e-12).all() and h[-1] == 0.0 and 0.0 <= h[0] <= cfg.pinch_descent_m
        assert np.allclose(grasp.wrist(1.0), grasp.T_wrist)
        assert np.isclose(np.linalg.norm(grasp.T_pre[:3, 3] - grasp.wrist(0.0)[:3, 3]), cfg.pregrasp_m)
        for s in np.linspace(0.0, 1.0, DESCENT_SAMPLES):
            geo.pose(grasp.wrist(s), closer.full(grasp.shape + s * (grasp.reach - grasp.shape)), T_o)
            assert geo.distance(rest, geo.table) >= cfg.table_clearance - 1e-9
            assert geo.distance(pinching, geo.table) >= -PINCH_TABLE_PRESS_M - 1e-9
        assert all(grasp.touched.values()), grasp.touched
        geo.pose(grasp.T_wrist, closer.full(grasp.reach), T_o)
        for f in closer.pinch_fingers:
            touch = (geo.touch_point(geo.finger[f], geo.obj) - T_o[:3, 3]) @ T_o[:3, :3]
            assert middle.contains(touch[None])[0], (f, touch)
    # the anchor: in to the descent's start, then down with the closing fingers to the grasp
    ref = task.reference
    grasp = max(cands, key=lambda g: g.descent[0])
    k_g = ref.steps // 2
    k_s = k_g - 24
    out = _trajectory(ref, grasp, grasp.shape, k_s, k_g, T_o, cfg, closer.full, geo)
    _, k_m = _window(ref, k_s, k_g, cfg)
    z = out.T_world_wrist[k_m : k_g + 1, 2, 3]
    assert np.isclose(z[0], grasp.wrist(0.0)[2, 3]) and np.isclose(z[-1], grasp.T_wrist[2, 3])
    assert (np.diff(z) <= 1e-12).all() and z[0] - z[-1] > 1e-4, z
