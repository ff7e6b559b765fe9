"""Stage 5's pieces: the offset backend, the refined record's overlays in MCAP, the checkpoint in the key."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from gen2real.hand import HandModel
from gen2real.piom.metrics import physical_metrics
from gen2real.piom.refine import grasp_frame, refine_with_offset
from tests.piom.synthetic import clean_sequence, sphere_sdf


def _hand_object(rng, frames=40):
    return clean_sequence(rng, frames).trajectories(15.0)


def test_the_offset_backend_moves_the_whole_hand_to_touch_the_object_at_the_grasp():
    hand, obj = _hand_object(np.random.default_rng(0))
    model = HandModel(n_points=128)
    up = np.array([0.0, 0.0, 0.02])
    lifted = replace(hand, transl=hand.transl + up, keypoints=hand.keypoints + up)
    (moved, same_obj), info = refine_with_offset(lifted, obj, sphere_sdf, model)
    f = info["grasp_frame"]
    assert f == grasp_frame(lifted, obj)
    assert same_obj is obj
    shift = moved.transl - lifted.transl
    assert np.allclose(shift, shift[0]) and np.allclose(moved.keypoints - lifted.keypoints, shift[0])  # one constant
    from gen2real.piom.metrics import signed_distances

    d = signed_distances(moved, obj, sphere_sdf, model)[f]
    assert abs(d.min()) < 1e-3  # touching at the grasp
    assert info["signed_distance_mm_before"] > d.min() * 1e3


def test_penetration_and_contact_distance_of_a_hand_pushed_into_the_object():
    hand, obj = _hand_object(np.random.default_rng(1))
    model = HandModel(n_points=128)
    clean = physical_metrics(hand, obj, sphere_sdf, model, hand, obj, contact_m=0.06)
    down = np.array([0.0, 0.0, 0.03])
    pushed = replace(hand, transl=hand.transl - down, keypoints=hand.keypoints - down)
    deep = physical_metrics(pushed, obj, sphere_sdf, model, hand, obj, contact_m=0.06)
    assert deep["penetration_mm"] > clean["penetration_mm"]
    assert deep["contact_fingers"] == clean["contact_fingers"] > 0  # contact is judged on the truth


def test_the_refined_record_carries_its_overlays_through_mcap(tmp_path):
    from artifacts_schema.mcap_io import McapReader
    from artifacts_schema.perception import InteractionTrajectoryRecord

    hand, obj = _hand_object(np.random.default_rng(2), 12)
    other_h, other_o = _hand_object(np.random.default_rng(3), 12)
    clouds = tuple(np.zeros((3, 3), np.float32) for _ in range(12))
    rec = InteractionTrajectoryRecord.from_trajectories(
        hand, obj, object_id="x", video_id="v", backend="piom-model", hand_backend="fit", object_backend="register",
        T_world_camera=np.repeat(np.eye(4)[None], 12, 0), hand_points=clouds, object_points=clouds,
        overlays=(("parsed", other_h, other_o),))  # fmt: skip
    path = tmp_path / "interaction.mcap"
    rec.write_mcap(path, {"stage": "piom"}, {})
    back = InteractionTrajectoryRecord.read_mcap(path)
    ((name, h, o),) = back.overlays
    assert name == "parsed"
    assert np.array_equal(h.transl, other_h.transl) and np.array_equal(o.T_object, other_o.T_object)  # bit-exact
    with McapReader(path) as r:
        assert {"/parsed/hand/skeleton", "/parsed/object/pose", "/parsed/hand/state"} <= set(r.topics())


def test_the_checkpoint_enters_the_stage_key(tmp_path):
    from gen2real.config.schema import PIOMConfig
    from gen2real.piom.modeling import PIOM
    from gen2real.piom.train import save_checkpoint
    from tasks.identity import backend_identity

    a, b = tmp_path / "a.pt", tmp_path / "b.pt"
    torch.manual_seed(0)
    save_checkpoint(a, PIOM(PIOMConfig().model), {})
    torch.manual_seed(1)
    save_checkpoint(b, PIOM(PIOMConfig().model), {})
    ida = backend_identity("piom", PIOMConfig(weights=str(a)), tmp_path / "memo")
    idb = backend_identity("piom", PIOMConfig(weights=str(b)), tmp_path / "memo")
    assert ida["weights"] != idb["weights"] and ida["weights"].startswith("sha256:")
    assert backend_identity("piom", PIOMConfig(backend="offset", weights=str(a))) == {"backend": "offset"}
    assert backend_identity("piom_train", PIOMConfig(weights=str(a))) == {}  # training reads no checkpoint


def test_a_missing_checkpoint_fails_the_run_before_the_first_stage(tmp_path):
    from flows.validate import validate_run
    from gen2real.errors import RunCheckError

    with pytest.raises(RunCheckError, match=r"stage piom: piom.weights=./nope.pt.: no checkpoint"):
        validate_run("025_mug", None, "quick", 0, ["piom.weights=/nope.pt"], None)


def test_off_on_the_command_line_turns_the_stage_off():
    # YAML reads a bare `off` as false: --set piom.backend=off must still mean the backend `off`
    from flows.stages import planned, stage_names
    from gen2real.config import load_config

    off = load_config("quick", ["piom.backend=off"])
    assert off.piom.backend == "off" and "piom" not in stage_names(planned(off))
    assert "piom" in stage_names(planned(load_config("quick", [])))


def test_table_iii_goals_are_judged_against_the_parsed_row():
    import pandas as pd

    from gen2real.piom.metrics import TABLE_III_COLUMNS, table_iii_goals

    cols = [k for k, _ in TABLE_III_COLUMNS]
    parsed = dict.fromkeys(cols, 20.0)
    full = {**dict.fromkeys(cols, 5.0), "mpjpe_mm": 9.0, "penetration_mm": 12.0}  # penetration cut 40 %: missed
    worse = {**full, "mpjpe_mm": 11.0}
    mean = pd.DataFrame([parsed, worse, full], index=["Parsed", "no_pgca", "full"])
    goals = {g["goal"]: g["met"] for g in table_iii_goals(mean)}
    assert goals["hand MPJPE ≤ 10 mm"] and goals["hand jerk error cut by ≥ 70 %"]
    assert not goals["penetration depth cut by ≥ 50 %"]
    assert goals["no_pgca worse than PIOM on MPJPE"]
    assert table_iii_goals(mean.drop(index="full")) == []


def test_a_reversed_hand_shows_as_half_a_turn_of_wrist_error():
    """Table III's per-sequence rows carry the parse's wrist rotation error: a hand fitted
    reversed (the wrist where the fingers are) is ~180 degrees, which a refiner is not for."""
    from scipy.spatial.transform import Rotation

    from gen2real.perception.object_track import sample_model
    from gen2real.piom.metrics import trajectory_errors

    hand, obj = _hand_object(np.random.default_rng(2))
    points = sample_model(*_cube(), 200, 0)[0]
    same = trajectory_errors(hand, obj, hand, obj, points)
    assert same["wrist_rotation_deg"] < 1e-6 and same["mpjpe_mm"] < 1e-6
    flip = Rotation.from_rotvec(hand.global_orient) * Rotation.from_rotvec([0.0, 0.0, np.pi])  # about the palm normal
    reversed_hand = replace(hand, global_orient=flip.as_rotvec()).with_keypoints()
    bad = trajectory_errors(reversed_hand, obj, hand, obj, points)
    assert bad["wrist_rotation_deg"] == pytest.approx(180.0, abs=1e-3)
    assert bad["mpjpe_mm"] > 50.0


def _cube():
    import trimesh

    box = trimesh.creation.box((0.05, 0.05, 0.05))
    return np.asarray(box.vertices), np.asarray(box.faces)


def test_the_hand_error_splits_into_wrist_position_wrist_rotation_and_fingers():
    import pandas as pd
    from scipy.spatial.transform import Rotation

    from gen2real.piom.error_parts import error_parts_table, hand_error_parts

    hand, _ = _hand_object(np.random.default_rng(5))
    k = hand.keypoints
    assert all(v < 1e-9 for v in hand_error_parts(k, k).values())
    # a constant shift: all wrist position, nothing else
    moved = hand_error_parts(k + np.array([0.0, 0.01, 0.0]), k)
    assert moved["wrist_position_mm"] == pytest.approx(10.0)
    assert moved["root_relative_mpjpe_mm"] < 1e-9 and moved["pa_mpjpe_mm"] < 1e-9
    # the whole hand turned about its wrist: root-relative error, but the fingers are right
    turn = Rotation.from_rotvec([0.0, 0.0, 0.3])
    turned = hand_error_parts(k[:, :1] + turn.apply((k - k[:, :1]).reshape(-1, 3)).reshape(k.shape), k)
    assert turned["wrist_position_mm"] < 1e-9 and turned["pa_mpjpe_mm"] < 1e-6
    assert turned["root_relative_mpjpe_mm"] > 5.0
    # the fingers bent: what no rigid alignment removes
    bent = replace(hand, pose=hand.pose + 0.4).with_keypoints()
    parts = hand_error_parts(bent.keypoints, k)
    assert parts["pa_mpjpe_mm"] > 2.0 and parts["wrist_position_mm"] < 1e-9
    with pytest.raises(ValueError, match=r"\(T, 21, 3\)"):
        hand_error_parts(k[:, :20], k)
    # the table: every sequence, and those whose parse was not reversed
    rows = [{"variant": v, "object_id": o, "strategy": "s", "seed": 0, "mpjpe_mm": m, "wrist_position_mm": 1.0,
             "wrist_rotation_deg": w, "root_relative_mpjpe_mm": 2.0, "pa_mpjpe_mm": 3.0}
            for o, w, base in (("a", 170.0, 100.0), ("b", 10.0, 20.0))
            for v, m in (("Parsed", base), ("full", base / 2))]  # fmt: skip
    md = error_parts_table(pd.DataFrame(rows), ["Parsed", "full"], {"full": "PIOM"})
    assert "| PIOM | 30.00 |" in md and "(the 1 not reversed)" in md and "| PIOM | 10.00 |" in md
