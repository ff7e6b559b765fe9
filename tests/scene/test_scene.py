"""Stage 0 library: camera geometry round trips, seeded placement, every YCB object."""

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from gen2real.config import load_config
from gen2real.geometry import backproject, transform_points
from gen2real.objects.collision import build_collision_asset
from gen2real.scene import make_scene
from gen2real.sim import ObjectBody


def _scene(catalog, record, cfg, seed, object_id="025_mug"):
    info = catalog.get(object_id)
    mesh = info.load_mesh()
    body = ObjectBody((mesh.vertices, mesh.faces), record.parts, record.mass)
    res = make_scene(
        body,
        cfg.scene,
        seed,
        object_id=object_id,
        object_name=info.name,
        collision_asset_id="0" * 64,
        source_mesh_sha256=info.mesh_sha256,
    )
    return res, mesh


def test_depth_back_projects_onto_the_posed_mesh_and_the_table(catalog, mug_collision, quick_config):
    """pose → pixels → points → same surface: intrinsics, extrinsics and depth agree."""
    bare = quick_config.model_copy(update={"scene": quick_config.scene.model_copy(update={"props": ()})})
    res, mesh = _scene(catalog, mug_collision[0], bare, seed=3)  # no props: every point is table or mug
    rec = res.record
    pts = transform_points(rec.T_world_camera, backproject(rec.depth, rec.camera.K))
    on_table = np.abs(pts[:, 0]) < 0.3
    off_mug = np.linalg.norm(pts[:, :2] - res.record.T_world_object[:2, 3], axis=1) > 0.08  # not its rim's foot
    table = pts[on_table & off_mug & (pts[:, 2] < 0.001) & (pts[:, 2] > -0.01)]
    assert len(table) > 1000 and np.abs(table[:, 2]).max() < 5e-4  # the table top is z = 0
    posed = mesh.copy().apply_transform(rec.T_world_object)
    above = pts[on_table & (pts[:, 2] > 0.004)]
    surface, _ = trimesh.sample.sample_surface(posed, 100_000, seed=0)
    dist, _ = cKDTree(surface).query(above)
    assert len(above) > 50
    assert np.median(dist) < 1e-3 and np.percentile(dist, 95) < 2.5e-3


def test_object_is_seen_where_its_pose_says(catalog, mug_collision, quick_config):
    res, _ = _scene(catalog, mug_collision[0], quick_config, seed=0)
    rec = res.record
    centre = rec.T_world_object[:3, 3] + [0, 0, 0.04]
    c = np.linalg.inv(rec.T_world_camera) @ np.append(centre, 1.0)
    u, v = (rec.camera.K @ (c[:3] / c[2]))[:2]
    assert 0 <= u < rec.camera.width and 0 <= v < rec.camera.height
    # the object is nearer the camera than the table behind it at that pixel
    assert 0 < rec.depth[round(v), round(u)] < c[2] + 0.06


def test_placement_is_seeded_and_within_range(catalog, mug_collision, quick_config):
    a, _ = _scene(catalog, mug_collision[0], quick_config, seed=7)
    b, _ = _scene(catalog, mug_collision[0], quick_config, seed=7)
    c, _ = _scene(catalog, mug_collision[0], quick_config, seed=8)
    assert np.array_equal(a.record.T_world_object, b.record.T_world_object)
    assert np.array_equal(a.record.rgb, b.record.rgb)
    assert not np.allclose(a.record.T_world_object, c.record.T_world_object)
    p = quick_config.scene.placement
    for r in (a, c):
        x, y = r.record.T_world_object[:2, 3]
        assert p.x_range[0] - 0.01 < x < p.x_range[1] + 0.01 and p.y_range[0] - 0.01 < y < p.y_range[1] + 0.01
        assert r.metrics["settle_tilt_deg"] < 3.0  # the mug rests upright


def test_camera_settings_change_the_image(catalog, mug_collision):
    cfg = load_config("quick", ["scene.camera.width=96", "scene.camera.height=72"])
    res, _ = _scene(catalog, mug_collision[0], cfg, seed=0)
    assert res.record.rgb.shape == (72, 96, 3) and res.record.depth.shape == (72, 96)
    assert res.record.camera.cx == 47.5


def _all_ids():
    from gen2real.objects import ObjectCatalog

    return ObjectCatalog().ids


@pytest.mark.slow
@pytest.mark.parametrize("object_id", _all_ids())
def test_every_ycb_object_gets_a_scene(catalog, object_id):
    """Any YCB id, not only the paper's six: it rests on the table and is seen in depth."""
    cfg = load_config("quick", ["collision.method=convex_hull"])
    record, _ = build_collision_asset(catalog.get(object_id), cfg.collision)
    res, mesh = _scene(catalog, record, cfg, seed=1, object_id=object_id)
    rec = res.record
    lowest = transform_points(rec.T_world_object, np.asarray(mesh.convex_hull.vertices))[:, 2].min()
    assert -0.003 < lowest < 0.004, f"{object_id} is not resting on the table (lowest point {lowest:.4f} m)"
    pts = transform_points(rec.T_world_camera, backproject(rec.depth, rec.camera.K))
    assert (pts[:, 2] > 0.004).sum() > 10, f"{object_id} is not visible in the depth image"
    assert rec.rgb.std() > 1.0


def test_object_framing_keeps_a_tall_object_and_the_room_above_it_in_view(catalog):
    """The bleach bottle (25 cm) was cut by the fixed camera's top edge, and with it the hand
    grasping it from above; framed on the object, the whole bottle and ``headroom_m`` above it
    project inside the image with the margin to spare, and the camera is no nearer than ``distance``."""
    from gen2real.geometry.camera import intrinsics_from_fovy
    from gen2real.scene.stage import camera_pose, object_bounds, sample_placement

    cfg = load_config("quick", ["collision.method=convex_hull"])
    record, _ = build_collision_asset(catalog.get("021_bleach_cleanser"), cfg.collision)
    T_obj = sample_placement(record.parts, cfg.scene, seed=0)
    box = object_bounds(record.parts, T_obj)
    c = cfg.scene.camera
    fx, fy, cx, cy = intrinsics_from_fovy(c.width, c.height, c.fovy_deg)
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    top = np.array([[x, y, box[1, 2] + c.headroom_m] for x in box[:, 0] for y in box[:, 1]])
    verts = np.concatenate([transform_points(T_obj, v) for v, _ in record.parts] + [top])

    def vertical_span(T):
        p = transform_points(np.linalg.inv(T), verts)
        v = (p @ K.T)[:, 1] / p[:, 2]
        return v.min() / c.height, v.max() / c.height

    fixed = camera_pose(cfg.scene.model_copy(update={"camera": c.model_copy(update={"framing": "fixed"})}), box)
    assert vertical_span(fixed)[0] < 0.0  # the top is out of the fixed camera's view
    framed = camera_pose(cfg.scene, box)
    lo, hi = vertical_span(framed)
    assert c.margin - 1e-6 <= lo and hi <= 1 - c.margin + 1e-6
    target = (box[0] + box[1] + [0, 0, c.headroom_m]) / 2
    assert np.linalg.norm(framed[:3, 3] - target) >= c.distance - 1e-9
    # a small object keeps the configured distance
    mug, _ = build_collision_asset(catalog.get("025_mug"), cfg.collision)
    mug_box = object_bounds(mug.parts, sample_placement(mug.parts, cfg.scene, seed=0))
    mug_target = (mug_box[0] + mug_box[1] + [0, 0, c.headroom_m]) / 2
    assert np.linalg.norm(camera_pose(cfg.scene, mug_box)[:3, 3] - mug_target) == pytest.approx(c.distance)


def test_a_perceived_pose_tilted_off_its_resting_pose_is_set_upright_before_it_settles(quick_config):
    """A tall box (the sugar box's 0.049 x 0.094 x 0.176 m) perceived 18 degrees off upright,
    towards its narrow side, tips over when settled as perceived (it tips at 15.6 degrees; the real
    sugar box of the sweep, perceived 5 degrees off, was settled mid-fall at 17);
    snapped onto its nearest stable pose it stands, its yaw and place kept. A pose too far from any
    resting pose (40 degrees) is not snapped."""
    from scipy.spatial.transform import Rotation

    from gen2real.scene.stage import settle_on_table, snap_upright

    box = trimesh.creation.box(extents=(0.049, 0.094, 0.176))
    box.apply_translation((0.0, 0.0, 0.088))  # its frame on its base, as a YCB scan's
    obj = ObjectBody((np.asarray(box.vertices), np.asarray(box.faces)), ((np.asarray(box.vertices),
                     np.asarray(box.faces)),), 0.514)  # fmt: skip
    tilted = np.eye(4)
    tilted[:3, :3] = Rotation.from_euler("ZY", [35.0, 18.0], degrees=True).as_matrix()
    tilted[:3, 3] = (0.01, -0.02, 0.0)

    def tilt(T):
        return float(np.degrees(np.arccos(np.clip(T[2, 2], -1.0, 1.0))))

    snapped = snap_upright(obj, tilted)
    assert tilt(snapped) < 1e-6 and np.allclose(snapped[:3, 3], tilted[:3, 3])
    yaw = np.degrees(np.arctan2(snapped[1, 0], snapped[0, 0]))
    assert abs(yaw - 35.0) < 2.0  # the smallest turn: the yaw stays
    cfg = quick_config.scene.model_copy(update={"settle_seconds": 1.5})
    assert tilt(settle_on_table(obj, cfg, tilted, snap=True)) < 1.0  # it stands
    assert tilt(settle_on_table(obj, cfg, tilted)) > 60.0  # as perceived: it falls over
    far = tilted.copy()
    far[:3, :3] = Rotation.from_euler("x", 40.0, degrees=True).as_matrix()
    assert np.array_equal(snap_upright(obj, far), far)


def test_settling_waits_until_the_object_is_at_rest(quick_config):
    """A tall box put just past its tipping angle topples slowly: after ``settle_seconds`` alone it
    is still falling (the Windex bottle of the sweep was recorded so, mid-fall at 32 degrees); the
    settling goes on until it lies at rest."""
    from scipy.spatial.transform import Rotation

    from gen2real.scene.stage import settle_on_table

    box = trimesh.creation.box(extents=(0.04, 0.06, 0.2))
    box.apply_translation((0.0, 0.0, 0.1))
    obj = ObjectBody((np.asarray(box.vertices), np.asarray(box.faces)), ((np.asarray(box.vertices),
                     np.asarray(box.faces)),), 0.3)  # fmt: skip
    start = np.eye(4)
    start[:3, :3] = Rotation.from_euler("y", np.degrees(np.arctan2(0.04, 0.2)) + 0.3, degrees=True).as_matrix()

    def tilt(T):
        return float(np.degrees(np.arccos(np.clip(T[2, 2], -1.0, 1.0))))

    cfg = quick_config.scene.model_copy(update={"settle_seconds": 0.6})
    hurried = settle_on_table(obj, cfg.model_copy(update={"settle_max_seconds": 0.6}), start)
    assert 15.0 < tilt(hurried) < 80.0  # caught mid-fall
    assert abs(tilt(settle_on_table(obj, cfg, start)) - 90.0) < 2.0  # lying, at rest
