"""Configuration records: the one source of every setting's default and its description.

Every model forbids unknown keys and is immutable. Every field carries its default and a
``description`` (``gen2real config`` prints them); profiles in ``configs/profiles/`` overlay sizes
and counts, ``--set a.b=v`` overrides a key.

Units: metres, seconds, radians; degrees where the field name ends in ``_deg``.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from gen2real.config_base import RGBA, Friction, Range, _Config, check_range
from gen2real.piom.configuration import PIOMConfig


class StoreConfig(_Config):
    """Where artifacts are stored."""

    root: str | None = Field(None, description="fsspec URL of the artifact store; null means <GEN2REAL_HOME>/store")


class CollisionConfig(_Config):
    """Convex decomposition of an object mesh (CoACD, Wei et al. 2022), cached as a CollisionAsset artifact."""

    method: Literal["coacd", "convex_hull"] = Field(
        "coacd", description="coacd (convex decomposition) | convex_hull (one hull, fast)"
    )
    target_faces: int = Field(
        1500, ge=100, description="faces left by quadric decimation before decomposition (open3d)"
    )
    threshold: float = Field(0.05, gt=0.0, le=1.0, description="coacd concavity threshold")
    max_convex_hull: int = Field(16, ge=-1, description="most convex parts kept (-1: no limit)")
    preprocess_mode: Literal["on", "off", "auto"] = Field(
        "off", description="coacd manifold preprocessing: on | off | auto"
    )
    resolution: int = Field(2000, ge=100, description="coacd sampling resolution")
    mcts_iterations: int = Field(150, ge=10, description="coacd Monte-Carlo tree search iterations")
    seed: int = Field(0, description="coacd random seed")


class TableConfig(_Config):
    """The table the object stands on (its top is world z = 0)."""

    size: tuple[float, float] = Field((0.8, 0.6), description="m, x and y extent of the table top")
    friction: Friction = Field((1.0, 0.005, 0.0001), description="MuJoCo friction: sliding, torsional, rolling")
    rgba: RGBA = Field((0.42, 0.45, 0.5, 1.0), description="colour; cool grey, unlike skin, as a hand segmenter wants")


class ObjectLookConfig(_Config):
    """The object's colour and physical material."""

    rgba: RGBA = Field((0.85, 0.85, 0.82, 1.0), description="colour of the object's visual mesh")
    density: float = Field(500.0, gt=0.0, description="kg/m^3, for objects without a catalogued mass")
    friction: Friction = Field((1.0, 0.005, 0.0001), description="MuJoCo friction: sliding, torsional, rolling")


class PlacementConfig(_Config):
    """The object keeps its canonical YCB upright and gets a seeded random planar pose."""

    x_range: Range = Field((-0.06, 0.06), description="m, range of the object's x position on the table")
    y_range: Range = Field((-0.06, 0.06), description="m, range of the object's y position on the table")
    yaw_range_deg: Range = Field((-180.0, 180.0), description="range of the object's yaw about the vertical")
    drop_height: float = Field(0.002, ge=0.0, le=0.1, description="m above the table before settling")

    @model_validator(mode="after")
    def _ranges(self) -> PlacementConfig:
        for name in ("x_range", "y_range", "yaw_range_deg"):
            check_range(name, getattr(self, name))
        return self


class CameraConfig(_Config):
    """A pinhole camera looking at ``look_at`` from a spherical offset."""

    width: int = Field(320, ge=16, le=4096, description="px, image width")
    height: int = Field(240, ge=16, le=4096, description="px, image height")
    fovy_deg: float = Field(50.0, gt=1.0, lt=170.0, description="vertical field of view")
    distance: float = Field(0.45, gt=0.05, description="m from the look-at point (object framing: the nearest)")
    elevation_deg: float = Field(45.0, gt=-89.0, lt=89.9, description="above the table plane")
    azimuth_deg: float = Field(180.0, description="0 looks along +x (camera on the -x side); 180: camera on +x side")
    look_at: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.05), description="m, the point looked at (fixed framing; object framing aims at the object)"
    )
    znear: float = Field(0.05, gt=0.0, description="m, near clip plane")
    zfar: float = Field(3.0, gt=0.0, description="m, far clip plane; depth beyond is invalid (0)")
    framing: Literal["object", "fixed"] = Field(
        "object",
        description=(
            "object: aim at the placed object and back off from distance (never nearer) until the object and "
            "headroom_m above it (the hand over a top grasp) fit the image with margin to spare on each side, "
            "as one frames a photo; fixed: look_at and distance as given"
        ),
    )
    headroom_m: float = Field(0.12, ge=0.0, description="m above the object's top kept in view (object framing)")
    margin: float = Field(
        0.08, ge=0.0, lt=0.5, description="fraction of the width / height left free on each side (object framing)"
    )
    max_distance: float = Field(1.5, gt=0.05, description="m, the farthest object framing backs off")

    @model_validator(mode="after")
    def _clip(self) -> CameraConfig:
        if self.znear >= self.zfar:
            raise ValueError(f"znear ({self.znear}) must be below zfar ({self.zfar})")
        if self.max_distance < self.distance:
            raise ValueError(f"max_distance ({self.max_distance}) must not be below distance ({self.distance})")
        return self


class RenderConfig(_Config):
    """MuJoCo renderer switches."""

    shadows: bool = Field(False, description="draw shadows")
    reflections: bool = Field(False, description="draw reflections")
    skybox: bool = Field(False, description="draw the skybox")


class PropConfig(_Config):
    """A static, visual-only shape standing on the table (no collision): the background
    structure any real scene has, which camera-motion estimation needs (a bare table top is a
    plane, along which registration slides)."""

    shape: Literal["box", "cylinder"] = Field("box", description="box | cylinder")
    xy: tuple[float, float] = Field((-0.3, 0.2), description="m, centre on the table top")
    size: tuple[float, float, float] = Field(
        (0.05, 0.04, 0.07), description="m; box: half extents; cylinder: (radius, unused, half height)"
    )
    yaw_deg: float = Field(0.0, description="rotation about the vertical")
    rgba: RGBA = Field((0.25, 0.35, 0.6, 1.0), description="colour")


_DEFAULT_PROPS = (
    PropConfig(shape="box", xy=(-0.30, 0.20), size=(0.05, 0.04, 0.07), yaw_deg=20.0, rgba=(0.25, 0.35, 0.6, 1.0)),
    PropConfig(shape="cylinder", xy=(-0.32, -0.18), size=(0.04, 0.0, 0.09), rgba=(0.3, 0.5, 0.35, 1.0)),
    PropConfig(shape="box", xy=(-0.15, 0.26), size=(0.06, 0.03, 0.03), yaw_deg=-35.0, rgba=(0.45, 0.4, 0.55, 1.0)),
)


class SceneConfig(_Config):
    """Stage 0: the object on a table and the first RGB-D frame."""

    backend: Literal["mujoco"] = Field("mujoco", description="mujoco: the YCB mesh on a table, rendered with MuJoCo")
    timestep: float = Field(0.002, gt=0.0, le=0.02, description="s, physics step used to settle the object")
    settle_seconds: float = Field(0.6, ge=0.0, le=10.0, description="s of free fall and settling after placement")
    settle_max_seconds: float = Field(
        4.0, ge=0.0, le=20.0, description="s; settling goes on past settle_seconds while the object still moves, up to "
        "this (a Windex bottle toppling over its sprayer head was recorded mid-fall, 32 deg and 9 cm/s, after 0.6 s)",
    )  # fmt: skip
    settle_speed_mps: float = Field(
        0.003, gt=0.0, description="m/s; the object is at rest when no point of it moves faster (its centre's speed "
        "plus its turn rate times its size)",
    )  # fmt: skip
    table: TableConfig = Field(TableConfig(), description="the table the object stands on")
    object: ObjectLookConfig = Field(ObjectLookConfig(), description="the object's colour and material")
    placement: PlacementConfig = Field(PlacementConfig(), description="the object's seeded random planar pose")
    camera: CameraConfig = Field(CameraConfig(), description="the camera of the first frame and of the video")
    render: RenderConfig = Field(RenderConfig(), description="renderer switches")
    props: tuple[PropConfig, ...] = Field(
        _DEFAULT_PROPS,
        description=(
            "static background shapes on the far side of the table, drawn only (no collision): the 3-D structure "
            "camera-motion estimation (stage 4) registers; []: none"
        ),
    )


class GraspConfig(_Config):
    """Human grasp synthesis of the synthetic demonstrator (gen2real/demo/grasp.py)."""

    restarts: int = Field(16, ge=1, le=256, description="initial hand poses optimised in one batch")
    iterations: int = Field(300, ge=1, description="optimiser steps per restart")
    lr: float = Field(0.01, gt=0.0, description="optimiser learning rate")
    max_part_points: int = Field(1200, ge=50, description="surface points sampled on the grasped part")
    contact_tolerance: float = Field(0.005, gt=0.0, description="m, a fingertip this close to the surface touches")
    max_penetration: float = Field(0.005, gt=0.0, description="m, deepest skin penetration of a valid grasp")
    side_level_deg: float = Field(
        25.0, ge=0.0, le=90.0, description="a power grasp from the side (of a computed strategy: level_wrap) keeps its "
        "fingers within this many degrees of level, wrapped around a standing body, not along it (0: any direction; "
        "the parsed mustard bottle's anchor replay 2 % at 0, 100 % at 25)",
    )  # fmt: skip


class DefectsConfig(_Config):
    """The defects of generated video, added by the synthetic demonstrator (each 0 = off)."""

    hand_jitter_m: float = Field(0.004, ge=0.0, description="m, sigma of per-frame wrist position noise")
    hand_jitter_rad: float = Field(0.03, ge=0.0, description="rad, sigma of per-frame joint angle noise")
    penetration_m: float = Field(0.006, ge=0.0, description="m the hand is pushed into the object while holding it")
    object_position_drift_m: float = Field(0.015, ge=0.0, description="m, total slow drift of the object over the clip")
    object_scale_drift: float = Field(
        0.04, ge=0.0, le=0.5, description="fraction the object's apparent size grows by over the clip"
    )
    camera_drift_m: float = Field(0.01, ge=0.0, description="m, total camera translation drift")
    camera_drift_deg: float = Field(1.0, ge=0.0, description="total camera rotation drift")
    flicker: float = Field(0.04, ge=0.0, le=0.5, description="sigma of the per-frame brightness gain")


class KlingConfig(_Config):
    """Kling AI image-to-video API (keys from KLING_ACCESS_KEY / KLING_SECRET_KEY)."""

    api_base: str = Field("https://api-singapore.klingai.com", description="base URL of the Kling API")
    model_name: str = Field("kling-v2-1", description="Kling model that generates the video")
    mode: Literal["std", "pro"] = Field("std", description="generation mode: std | pro")
    duration: Literal["5", "10"] = Field(
        "5", description="s of video generated: '5' | '10' (a string, as the API takes)"
    )
    poll_interval: float = Field(5.0, gt=0.0, description="s, first poll delay (then backoff)")
    timeout: float = Field(900.0, gt=0.0, description="s, deadline for a generation")


class VideoConfig(_Config):
    """Stage 1: the hand-object video (``synthetic`` demonstrator or the ``kling`` API)."""

    backend: Literal["synthetic", "kling"] = Field(
        "synthetic", description="synthetic (offline demonstrator) | kling (image-to-video API)"
    )
    fps: float = Field(15.0, gt=0.0, le=60.0, description="frames per second")
    duration: float = Field(4.0, ge=1.0, le=10.0, description="s, length of the clip")
    phases: tuple[float, float, float] = Field(
        (0.35, 0.5, 0.7), description="ends of approach, pre-shape and close (fractions of the clip); then lift"
    )
    approach_distance: float = Field(0.12, ge=0.0, description="m the hand travels in along the approach direction")
    lift_height: float = Field(0.10, ge=0.0, description="m the object is lifted")
    hand_points: int = Field(778, ge=64, description="skin points of the rendered hand model")
    visible_sense: bool = Field(
        False,
        description="a strategy either of whose approach senses serves (a body from the side) is planned both ways "
        "and filmed in the one whose hand the camera sees more of at the grasp. Off by default: on the sugar box it "
        "halved the hand parse's error (MPJPE 31.7 to 16.0 mm) but the other sense's grasp (wrist above the box) did "
        "not lift either, and the can's 100 % came from the sense it would flip (stop 41)",
    )
    grasp: GraspConfig = Field(GraspConfig(), description="the demonstrator's grasp synthesis")
    defects: DefectsConfig = Field(DefectsConfig(), description="the defects of generated video")
    kling: KlingConfig = Field(KlingConfig(), description="the kling backend's API client")

    @model_validator(mode="after")
    def _phases(self) -> VideoConfig:
        a, b, c = self.phases
        if not 0.0 < a < b < c < 1.0:
            raise ValueError(f"phases must be increasing fractions in (0, 1), got {self.phases}")
        return self


class MonoSimConfig(_Config):
    """How the ``mono-sim`` backend degrades rendered depth like a monocular video-depth network."""

    scale_range: Range = Field((0.5, 2.0), description="range of the one unknown scale per sequence")
    shift_range: Range = Field((-0.2, 0.2), description="m, range of the one unknown shift per sequence")
    blur_px: float = Field(1.5, ge=0.0, description="px, sigma of the edge blur")
    noise: float = Field(0.01, ge=0.0, description="relative per-pixel noise")
    flicker: float = Field(0.03, ge=0.0, le=0.5, description="sigma of the per-frame scale flicker")


class DepthAlignConfig(_Config):
    """Global scale alignment to the Scene's first depth frame, then per-frame refinement."""

    robust_loss: Literal["linear", "huber", "soft_l1", "cauchy"] = Field(
        "soft_l1", description="scipy least_squares loss: linear | huber | soft_l1 | cauchy"
    )
    f_scale: float = Field(0.01, gt=0.0, description="m, inlier scale of the robust loss")
    per_frame: bool = Field(True, description="also refine each frame against the aligned first frame")
    max_pixels: int = Field(20000, ge=100, description="pixels sampled per fit")
    motion_aware: bool = Field(
        True, description="per-frame fit with the camera's motion (needs the intrinsics); false: pixelwise"
    )
    motion_pixels: int = Field(6000, ge=100, description="pixels sampled per motion-aware fit")
    motion_smooth_px: float = Field(
        2.0, ge=0.0, description="px, Gaussian sigma on both depths before the motion-aware fit"
    )
    motion_rounds: int = Field(6, ge=1, description="association rounds of the motion-aware fit")
    motion_gate_m: Range = Field(
        (0.05, 0.01), description="m, the motion-aware fit's point-to-plane gate, first round to last"
    )


class DepthConfig(_Config):
    """Stage 2: metric depth for every video frame."""

    backend: Literal["mono-sim", "network"] = Field(
        "mono-sim", description="mono-sim (emulated network, offline) | network (local weights)"
    )
    weights_path: str | None = Field(None, description="network: a local Depth Anything folder (transformers format)")
    mono_sim: MonoSimConfig = Field(MonoSimConfig(), description="how the mono-sim backend errs")
    align: DepthAlignConfig = Field(DepthAlignConfig(), description="metric alignment to the first depth frame")


class AdapterConfig(_Config):
    """Where a network backend runs: a local HTTP service (``service_url``) or a local checkout
    with its weights (``weights_path``). Neither set: the backend fails at once, saying so."""

    service_url: str | None = Field(None, description="URL of a local HTTP service running the model")
    weights_path: str | None = Field(None, description="a local checkout with the model's weights")
    timeout: float = Field(60.0, gt=0.0, description="s per request")


class ObjectParseConfig(_Config):
    """Object parsing (gen2real/perception/object_track.py): mesh registration and tracking."""

    backend: Literal["register", "foundationpose"] = Field(
        "register", description="register (global registration + ICP) | foundationpose (adapter)"
    )
    model_points: int = Field(3000, ge=100, description="mesh surface samples")
    voxel: float = Field(0.005, gt=0.0, description="m, FPFH / RANSAC resolution")
    inlier_m: float = Field(0.005, gt=0.0, description="m, an observed point this close to the mesh is explained")
    free_space_m: float = Field(
        0.01, gt=0.0, description="m, a mesh point this far in front of the depth floats in free space"
    )
    free_space_weight: float = Field(2.0, ge=0.0, description="weight of the free-space penalty in a pose's score")
    global_restarts: int = Field(6, ge=1, description="RANSAC seeds of a global registration")
    ransac_iterations: int = Field(100_000, ge=100, description="RANSAC iterations per global registration")
    icp_thresholds: tuple[float, ...] = Field(
        (0.02, 0.01, 0.005), description="m, ICP correspondence distances, coarse to fine"
    )
    gate_m: float = Field(
        0.02, gt=0.0, description="m, observed points farther than this from the last pose's mesh are dropped"
    )
    refit_fitness: float = Field(0.7, ge=0.0, le=1.0, description="tracked fitness below this: re-register globally")
    min_fitness: float = Field(0.5, ge=0.0, le=1.0, description="fitness below this: the frame is invalid")
    min_points: int = Field(40, ge=3, description="fewer object points: the frame is invalid")
    min_visible: float = Field(
        0.35, ge=0.0, le=1.0, description="least share of the posed mesh's silhouette the object's segment covers; "
        "less (occluded, by the hand): the frame is invalid, its pose filled by the align stage",
    )  # fmt: skip
    max_jump_m: float = Field(0.05, gt=0.0, description="m per frame; a larger jump is invalid")
    max_jump_deg: float = Field(30.0, gt=0.0, description="per frame; a larger turn is invalid")
    min_height: float = Field(0.008, ge=0.0, description="m above the table to be an object pixel")
    min_iou: float = Field(
        0.75, ge=0.0, le=1.0, description="first frame: least overlap of the segment and the posed mesh's silhouette"
    )
    off_centre_weight: float = Field(
        1.0, ge=0.0, description="first frame: preference for the component the view is framed on"
    )
    iou_depth_m: float = Field(
        0.01, ge=0.0, description="m; in that overlap a silhouette pixel whose depth is this close to the posed mesh's "
        "counts as matched, whichever segment holds it (a lying Windex bottle's sprayer head was segmented apart "
        "from its body, which alone reached an IoU of 0.68)",
    )  # fmt: skip
    foundationpose: AdapterConfig = Field(
        AdapterConfig(), description="the foundationpose backend's service or weights"
    )


class HandParseConfig(_Config):
    """Hand parsing (gen2real/perception/hand_fit.py): the hand model fitted to the depth."""

    backend: Literal["fit", "hamer"] = Field("fit", description="fit (model fitting to the depth) | hamer (adapter)")
    points: int = Field(300, ge=50, description="skin points of the fitted model")
    max_observed: int = Field(600, ge=50, description="observed hand points per frame")
    init_candidates: int = Field(
        24, ge=1, le=48, description="initial wrist orientations (the cube group's 24 rotations, twice)"
    )
    init_iterations: int = Field(60, ge=1, description="Adam steps of the batched initial candidates")
    init_keep: int = Field(4, ge=1, description="best candidates refined further")
    refine_iterations: int = Field(300, ge=1, description="optimiser steps refining the kept candidates")
    track_iterations: int = Field(100, ge=1, description="optimiser steps per tracked frame")
    lr: float = Field(0.02, gt=0.0, description="optimiser learning rate")
    stop_window: int = Field(
        10, ge=0, description="tracking: every this many steps, stop once the loss fell by < stop_tol (0: off)"
    )
    stop_tol: float = Field(0.01, ge=0.0, description="relative loss decrease of the early stop (see stop_window)")
    chamfer_weight: float = Field(1.0, ge=0.0, description="weight of the observed-to-skin distance (chamfer)")
    reverse_weight: float = Field(
        0.3, ge=0.0, description="weight of the visible skin-to-observed distance (reverse chamfer)"
    )
    silhouette_weight: float = Field(0.5, ge=0.0, description="weight of skin points projecting outside the hand mask")
    penetration_weight: float = Field(
        1.0, ge=0.0, description="weight of skin inside the tracked object (its posed mesh samples)"
    )
    surface_points: int = Field(800, ge=10, description="object surface samples of the penetration term")
    limit_weight: float = Field(1.0, ge=0.0, description="weight of joint angles outside the anatomical limits")
    temporal_weight: float = Field(
        0.05, ge=0.0, description="weight of the joint angles' change from the previous frame"
    )
    wrist_temporal_weight: float = Field(
        1.0, ge=0.0, description="weight of the wrist's position and rotation change from the previous frame"
    )
    clip_m: float = Field(0.02, gt=0.0, description="m, distances are clipped here (robust to outliers)")
    min_pixels: int = Field(30, ge=1, description="fewer hand pixels: no hand in the frame")
    max_residual_m: float = Field(0.012, gt=0.0, description="m, mean observed-to-skin distance of a valid fit")
    residual_scale_m: float = Field(0.004, gt=0.0, description="m; a fit's confidence = exp(-residual / this)")
    refit_residual_m: float = Field(0.008, gt=0.0, description="m, a tracked fit worse than this restarts")
    reinit_every: int = Field(
        0,
        ge=0,
        description=(
            "every this many tracked frames the initialisation runs again and its fit replaces the tracked one "
            "where it explains the frame better (0: off). Off by default: measured at 10, the banana's palm-up hand "
            "(defects off) was mended, 54.4 -> 14.5 mm, but during a grasp the fingers behind the object leave a "
            "wrong fit the lower loss: cracker box 31.6 -> 53.5, bleach cleanser 14.8 -> 32.5 mm (defects on)"
        ),
    )
    flip_every: int = Field(
        10,
        ge=0,
        description=(
            "every this many tracked frames, the tracked hand is also turned 180 degrees about each of its "
            "wrist frame's axes (about the skin's centroid) and refitted; the best such turn replaces the tracked "
            "fit where it explains the frame better by flip_margin (0: off). A depth-only fit can start a hand "
            "back to front (palm and back, or fingers and wrist, swapped) and tracking alone keeps it"
        ),
    )
    flip_margin: float = Field(
        0.75,
        gt=0.0,
        le=1.0,
        description=(
            "a turned fit replaces the tracked one where its data loss is below this ratio of the tracked one's, "
            "refitted alike. Measured on the held-out drill top pinch: a turn wins at 0.60-0.87 of the loss, "
            "and on its handle power grasp (fitted right) every turn costs 1.5-4.7 times as much"
        ),
    )
    flip_iterations: int = Field(
        300, ge=1, description="Adam steps of the three turned fits and of the tracked one they are weighed against"
    )
    backward_pass: bool = Field(
        True, description="also track each frame backward from its successor; keep the better fit"
    )
    max_wrist_turn_deg_s: float = Field(
        720.0,
        gt=0.0,
        description=(
            "deg/s, the fastest a human wrist turns between two frames: in the backward pass a frame whose forward "
            "fit turns faster than this to its successor's takes the backward fit even where the forward one explains "
            "it a little better (a back-to-front fit before a flip check turned it round). Reach-to-grasp wrists "
            "peak near 100-200 deg/s; the banana's parse turned 126 deg in one 67 ms frame, 150-170 deg off the truth"
        ),
    )
    init_flexion: float = Field(
        0.1, ge=0.0, le=1.0, description="fraction of each joint's flexion range in the initial poses (0: straight)"
    )
    fit_scale: bool = Field(
        False, description="fit the hand's scale on the first frame (biased from one view: 0.92 on a unit hand)"
    )
    hamer: AdapterConfig = Field(AdapterConfig(), description="the hamer backend's service or weights")


class ParseConfig(_Config):
    """Stage 3: the hand and the object parsed from the video and its depth."""

    hand: HandParseConfig = Field(HandParseConfig(), description="the hand model fitted to the depth")
    object: ObjectParseConfig = Field(ObjectParseConfig(), description="the object mesh registered and tracked")


class CameraMotionConfig(_Config):
    """KISS-ICP on the static background (gen2real/perception/camera_motion.py)."""

    mode: Literal["keyframe", "odometry"] = Field(
        "keyframe",
        description="keyframe (each frame registered to the first frame's map) | odometry (KISS-ICP odometry)",
    )
    voxel_size: float = Field(0.005, gt=0.0, description="m, KISS-ICP voxel size")
    max_range: float = Field(3.0, gt=0.0, description="m, background points farther from the camera are dropped")
    min_range: float = Field(0.05, ge=0.0, description="m, background points nearer the camera are dropped")
    schedule: tuple[tuple[float, float], ...] = Field(
        ((0.03, 0.01), (0.01, 0.003), (0.005, 0.0015)),
        description="m, (max correspondence distance, robust kernel scale) per keyframe pass, coarse to fine",
    )
    max_iterations: int = Field(100, ge=1, description="ICP iterations per pass")
    initial_threshold: float = Field(0.02, gt=0.0, description="m, KISS-ICP's initial adaptive threshold")
    min_motion_th: float = Field(0.001, ge=0.0, description="m, KISS-ICP's least motion that adapts the threshold")
    constant_velocity: bool = Field(False, description="predict each frame's pose with a constant-velocity model")
    max_points: int = Field(6000, ge=100, description="background points per frame")
    normal_bins: int = Field(
        4, ge=1, description="bins per axis of the normal directions the points are sampled evenly over"
    )
    min_points: int = Field(200, ge=10, description="fewer background points: the frame's motion is invalid")
    mask_dilation_px: int = Field(4, ge=0, description="px the hand and object masks grow by before they are cut out")
    smooth_px: float = Field(
        1.0, ge=0.0, description="px, Gaussian sigma on the background depth (a network's pixel noise)"
    )
    refine: Literal["gicp", "none"] = Field(
        "gicp", description="gicp (generalized ICP of each frame onto the first, open3d) | none"
    )
    refine_voxel: float = Field(0.006, gt=0.0, description="m, voxel size of the GICP refinement")
    refine_thresholds: tuple[float, ...] = Field(
        (0.01, 0.005), description="m, GICP correspondence distances, coarse to fine"
    )
    refine_points: int = Field(4000, ge=100, description="source points per GICP refinement (random subset)")


class AlignConfig(_Config):
    """Stage 4: hand ICP refinement, camera motion removed, everything in the world frame."""

    hand_icp: bool = Field(True, description="rigid ICP of the fitted hand onto its depth cloud (the paper's step)")
    hand_icp_threshold: float = Field(0.01, gt=0.0, description="m, hand ICP correspondence distance")
    camera: CameraMotionConfig = Field(CameraMotionConfig(), description="camera motion from the static background")
    cloud_points: int = Field(1500, ge=10, description="points per frame kept for the hand and object clouds")
    carry: bool = Field(
        True, description="an unseen object moves with the wrist once the gripping hand lifts it (false: it stays "
        "where last seen)",
    )  # fmt: skip
    grip_m: float = Field(
        0.03, gt=0.0, description="m; the hand grips the object when its thumb tip and another are this close to it, "
        "on opposite sides",
    )  # fmt: skip
    lift_m: float = Field(0.02, gt=0.0, description="m the gripping wrist rises before the unseen object goes with it")


class RetargetConfig(_Config):
    """Stage 6: kinematic retargeting of the human hand trajectory to the robot hand
    (objective and solver: :mod:`gen2real.retarget.optimizer`)."""

    method: Literal["optimize", "copy"] = Field(
        "optimize", description='optimize | copy (the paper\'s "No Retargeting": joint map and wrist copied)'
    )
    robot: str = Field("inspire_right", description="configs/robots/<name>.yaml, or a path to such a file")
    scale: float | Literal["auto"] = Field(
        1.0, description="human-to-robot hand scale about the wrist, in [0.2, 5]; auto: chain-length ratio"
    )
    orientation_weight: float = Field(0.05, ge=0.0, description="sqrt(λo), m per rad of wrist rotation error")
    joint_weight: float = Field(0.005, ge=0.0, description="sqrt(λa), m per rad of joint-map disagreement")
    wrist_position_weight: float = Field(
        0.0, ge=0.0, description="sqrt(λx), m per m of wrist position away from the human wrist (0: free, the paper's)"
    )
    shape_weight: float = Field(
        0.5, ge=0.0, description="sqrt(λk): the robot config's finger-shape keypoints, relative to the fingertips"
    )
    smooth_weight: float = Field(
        0.02, ge=0.0, description="temporal smoothness (joints per rad, wrist position unitless)"
    )
    iterations: int = Field(25, ge=1, description="Levenberg-Marquardt iterations (all frames at once)")
    restarts: int = Field(1, ge=0, description="restarts of the frames left above tolerance")
    tolerance: float = Field(0.002, gt=0.0, description="m, mean fingertip error that counts as solved")
    wrist_clearance_m: float | None = Field(
        0.045,
        ge=0.0,
        le=0.5,
        description="m, the robot wrist's lowest height over the table top (world z = 0), held exactly: the wrist is "
        "where the arm's flange meets the hand, and the UR5e's wrist-3 link ends in a 4.5 cm radius about it "
        "(gen2real.robot.ur5e), so a wrist lower than that puts the arm in the table whatever the hand's "
        "orientation. null: no floor (a hand on a floating wrist only). The copy method copies the human wrist",
    )
    render_frames: int = Field(4, ge=0, le=12, description="frames of the retargeted hand rendered over the object")

    @model_validator(mode="after")
    def _scale(self) -> RetargetConfig:
        if self.scale != "auto" and not 0.2 <= float(self.scale) <= 5.0:
            raise ValueError(f"scale must be 'auto' or in [0.2, 5], got {self.scale}")
        return self


class RewardConfig(_Config):
    """The paper's four reward terms, r = λo r_O + λw r_w + λq r_q + λc r_C: weights λ and each
    tracking term's error scales k (exp(-Σ k·error))."""

    object_weight: float = Field(1.0, ge=0.0, description="λo, weight of object tracking")
    wrist_weight: float = Field(0.3, ge=0.0, description="λw, weight of wrist tracking")
    finger_weight: float = Field(0.3, ge=0.0, description="λq, weight of finger joint tracking")
    contact_weight: float = Field(0.3, ge=0.0, description="λc, weight of fingertip contact")
    object_pos_scale: float = Field(40.0, gt=0.0, description="per m of object position error")
    object_rot_scale: float = Field(2.0, gt=0.0, description="per rad of object rotation error")
    object_vel_scale: float = Field(2.0, ge=0.0, description="per m/s of object velocity error")
    wrist_pos_scale: float = Field(30.0, gt=0.0, description="per m of wrist position error")
    wrist_rot_scale: float = Field(2.0, gt=0.0, description="per rad of wrist rotation error")
    wrist_vel_scale: float = Field(1.0, ge=0.0, description="per m/s of wrist velocity error")
    joint_scale: float = Field(3.0, gt=0.0, description="per rad of mean joint error")
    joint_vel_scale: float = Field(0.1, ge=0.0, description="per rad/s of mean joint velocity error")
    contact_force_threshold: float = Field(0.2, ge=0.0, description="N for a fingertip to count as touching")


class SuccessConfig(_Config):
    """The paper's success criteria (every control step of a trial must meet all four)."""

    rotation_deg: float = Field(30.0, gt=0.0, description="largest object rotation error (geodesic angle)")
    translation_m: float = Field(0.03, gt=0.0, description="m, largest object translation error")
    joint_position_m: float = Field(
        0.08, gt=0.0, description="m, largest mean per-joint (jointed link origin) position error"
    )
    fingertip_position_m: float = Field(0.06, gt=0.0, description="m, largest mean per-fingertip position error")


class AnchorConfig(_Config):
    """Grasp closure of the anchor (:mod:`gen2real.control.anchor`)."""

    closure: bool = Field(True, description="false: the anchor is the retargeted trajectory itself (the paper's)")
    lift_threshold: float = Field(0.005, gt=0.0, description="m the object reference rises to count as lifted")
    grasp_lead_seconds: float = Field(0.1, ge=0.0, description="s, the grasp frame comes this long before the lift")
    close_seconds: float = Field(
        0.8, gt=0.0, description="s of the closing window before the grasp frame at the least: the open hand "
        "goes to its stand-off (first quarter), moves in (second), then the fingers close (second half)",
    )  # fmt: skip
    pregrasp_m: float = Field(
        0.03, ge=0.0, description="m the open hand stands off the grasp along the palm normal before it moves in "
        "(a hand opened next to a free-standing box pushed it over)",
    )  # fmt: skip
    near_m: float = Field(
        0.03, ge=0.0, description="m; the closing window starts earlier where the retargeted hand first comes this "
        "close to the resting object",
    )  # fmt: skip
    window_max_seconds: float = Field(
        1.6, gt=0.0, description="s, the longest the closing window reaches back from the grasp frame"
    )
    touch_fraction: float = Field(
        0.7, gt=0.0, lt=1.0, description="share of the closing at which every finger reaches its first contact "
        "together (then the squeeze): a hand that closes one side first pushes a light object over",
    )  # fmt: skip
    palm_margin: float = Field(0.004, ge=0.0, description="m left between palm and object after the approach")
    approach_max: float = Field(0.05, ge=0.0, description="m, the furthest the wrist moves toward the object")
    squeeze: float = Field(0.25, ge=0.0, description="rad past first contact: the grip")
    contact_tolerance: float = Field(0.001, ge=0.0, description="m, a link this close touches")
    table_clearance: float = Field(
        0.002, ge=0.0, description="m the open hand is raised clear of the table before approaching"
    )
    opposition_candidates: int = Field(
        9, ge=2, description="thumb opposition values tried when the thumb misses the object"
    )
    sweep_step_m: float = Field(0.002, gt=0.0, description="m, step of the wrist's approach sweep")
    sweep_step_rad: float = Field(0.02, gt=0.0, description="rad, step of each finger's closing sweep")
    carry_to_reference: bool = Field(
        True, description="after the grasp, carry the object onto the reference (not its rest offset)"
    )
    carry_seconds: float = Field(0.4, gt=0.0, description="s over which that carrying correction blends in")
    search_candidates: int = Field(
        64, ge=0, description="lift test: perturbed grasps replayed, the best-holding one kept (0: off)"
    )
    search_offset_m: float = Field(0.04, ge=0.0, description="m, wrist offset range along and across the fingers")
    search_roll_deg: float = Field(30.0, ge=0.0, description="roll range about the palm normal")
    search_aimed: bool = Field(
        True, description="the search also tries the wrist turned to face the object (and its perturbations): a "
        "retargeted palm can face past it (a tall box's grasp closed on air)",
    )  # fmt: skip
    search_hold_m: float = Field(
        0.02, gt=0.0, description="m; a grasp holds when the object's height stays this close to the reference's"
    )
    search_shortlist: int = Field(
        12, ge=1, description="lift-tested candidates (smallest height error first) also tried in randomized trials"
    )
    search_trials: int = Field(
        16, ge=0, description="randomized replay trials per shortlisted grasp (control.randomize and the object's "
        "pose, as in training; the same trials for every candidate); the most successful is kept (0: the lift "
        "test alone decides)",
    )  # fmt: skip
    search_part_slack: float = Field(
        0.0625, ge=0.0, le=1.0, description="with the instruction's part known: the share of the randomized "
        "trials the kept grasp may succeed in less than the most successful one, for more fingertip contacts on "
        "that part (0.0625: one of 16)",
    )  # fmt: skip
    search_pinch: bool = Field(
        True, description="for a pinch strategy with a part (\"by its handle\", \"pinch the cap\"): thumb-index "
        "pinches aimed at the part join the search (the retargeted and aimed wrists can close on everything else)",
    )  # fmt: skip
    search_pinch_points: int = Field(
        16, ge=1, description="surface points of the part (farthest point sampling) each pinch is aimed at"
    )
    pinch_descent_m: float = Field(
        0.03, ge=0.0, description="m; where no pinch of the part clears the table with the wrist held (a lying "
        "marker: the opened fingers reach below the closed tips), the wrist may start this far higher and "
        "descend as the thumb and index close (0: never)",
    )  # fmt: skip


#: the hand action spaces' names before they were hand-agnostic (still read, as the new names)
ACTION_SPACE_ALIASES = {"actuators6": "actuators", "joints12": "joints"}


class RandomizeConfig(_Config):
    """What each trial draws beyond the object's planar pose (training and ``evaluate`` alike)."""

    base_error_m: float = Field(
        0.003,
        ge=0.0,
        le=0.05,
        description="m per axis: the arm base's calibration error, drawn once per trial as the sim twin draws it "
        "(rollout.base_tolerance_m). The floating hand lands where an arm on the erring base would put it, off "
        "where the controller believes it; the policy sees the believed wrist",
    )
    base_error_deg: float = Field(
        0.3, ge=0.0, le=5.0, description="deg per axis: the base calibration's rotation error, about the base "
        "(rollout.base_tolerance_deg; about 3.4 mm at the wrist at the default base's 0.65 m reach)",
    )  # fmt: skip
    base_T_world: tuple[float, float, float, float, float, float] = Field(
        (-0.65, 0.0, 0.0, 0.0, 0.0, 180.0),
        description="the arm's base the error is drawn about (x y z m, roll pitch yaw deg): rollout.base_T_world's "
        "default, where the policies are meant to run",
    )

    friction_scale: Range = Field(
        (0.8, 1.2),
        description="every contact's friction (the fingertips on the object, the object on the table) scaled by a "
        "factor drawn per trial: cardboard, paint and plastic on the RH56's rubber pads span about +-20 % of one value",
    )
    mass_scale: Range = Field(
        (0.85, 1.15),
        description="the object's mass (and inertia) scaled per trial: a real item's fill and packaging against the "
        "YCB catalogue's one weighed sample",
    )
    com_offset_m: float = Field(
        0.005, ge=0.0, le=0.05, description="m per axis (object frame): the centre of mass moved per trial; the "
        "scan's CoM assumes uniform density, a bottle's or can's contents do not",
    )  # fmt: skip
    hand_gain_scale: Range = Field(
        (0.9, 1.1),
        description="each hand actuator's position gain (stiffness) scaled per trial and actuator: the RH56's linear "
        "actuators differ from unit to unit and with load",
    )
    action_delay_s: Range = Field(
        (0.0, 0.016),
        description="s, each command takes effect this late within its period (drawn per trial, in physics steps): "
        "a Modbus round trip to the RH56 (about 10 ms) and the UR's RTDE cycle (2 ms)",
    )
    obs_object_position_m: float = Field(
        0.002, ge=0.0, le=0.05, description="m, std of the noise on the object position the policy sees, per step: "
        "the tracker on the twin's RGB-D is off by about that much",
    )  # fmt: skip
    obs_object_rotation_deg: float = Field(
        1.0, ge=0.0, le=20.0, description="deg, std of the noise on the object orientation the policy sees, per step"
    )
    obs_joint_rad: float = Field(
        0.005, ge=0.0, le=0.2, description="rad, std of the noise on the hand joints the policy sees: the RH56 reports "
        "its angles in 1/1000 of a stroke (about 1.7 mrad), with backlash",
    )  # fmt: skip
    obs_tip_force_n: float = Field(
        0.05, ge=0.0, le=2.0, description="N, std of the noise on each fingertip force the policy sees (the RH56's "
        "FORCE_ACT registers)",
    )  # fmt: skip

    @model_validator(mode="after")
    def _ranges(self) -> RandomizeConfig:
        for name in ("friction_scale", "mass_scale", "hand_gain_scale", "action_delay_s"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo <= hi:
                raise ValueError(f"control.randomize.{name} must be a range 0 <= low <= high, got {(lo, hi)}")
        return self

    def scaled(self, k: float) -> RandomizeConfig:
        """Every deviation from the nominal world ``k`` times as wide (0: none, 1: as configured)."""

        def around_one(r):
            return (max(0.0, 1.0 + k * (r[0] - 1.0)), 1.0 + k * (r[1] - 1.0))

        return self.model_copy(update={
            "base_error_m": k * self.base_error_m, "base_error_deg": k * self.base_error_deg,
            "friction_scale": around_one(self.friction_scale), "mass_scale": around_one(self.mass_scale),
            "com_offset_m": k * self.com_offset_m, "hand_gain_scale": around_one(self.hand_gain_scale),
            "action_delay_s": (k * self.action_delay_s[0], k * self.action_delay_s[1]),
            "obs_object_position_m": k * self.obs_object_position_m,
            "obs_object_rotation_deg": k * self.obs_object_rotation_deg,
            "obs_joint_rad": k * self.obs_joint_rad, "obs_tip_force_n": k * self.obs_tip_force_n,
        })  # fmt: skip

    def strength(self, name: str) -> RandomizeConfig:
        """The named strength: ``none`` (the nominal world), ``default`` (this config), ``strong`` (twice as wide)."""
        if name not in RANDOMIZE_STRENGTHS:
            raise ValueError(f"unknown randomization strength {name!r}; known: {', '.join(RANDOMIZE_STRENGTHS)}")
        return self.scaled(RANDOMIZE_STRENGTHS[name])

    @property
    def is_none(self) -> bool:
        return self == self.scaled(0.0)

    @classmethod
    def none(cls) -> RandomizeConfig:
        """No randomization beyond the object's pose (the nominal world)."""
        return cls().scaled(0.0)


#: named randomization strengths: how many times the configured widths
RANDOMIZE_STRENGTHS = {"none": 0.0, "default": 1.0, "strong": 2.0}


class ControlConfig(_Config):
    """The MuJoCo grasping environment (stage 7 trains in it, stage 8 evaluates in it)."""

    action_space: Literal["actuators", "joints"] = Field(
        "actuators",
        description="actuators: the hand's own actuators, couplings kept (what the real hand executes) | "
        "joints: every joint driven on its own (the paper's sim); sizes come from the robot config "
        "(actuators6 / joints12: the old names, read as these)",
    )
    timestep: float = Field(
        0.004, gt=0.0, le=0.01, description="s, physics step (0.002 gives the same replay outcomes at half the speed)"
    )
    control_hz: float = Field(15.0, gt=0.0, le=200.0, description="Hz, policy rate; the anchor is resampled to it")
    hold_seconds: float = Field(0.5, ge=0.0, description="s the last anchor frame is held after the reference ends")
    rest_reference: bool = Field(
        True,
        description="the object reference starts at the resting pose and holds it until the demonstration lifts "
        "the object, then joins the parse's motion (a parse's first-frame offset and its drift while the hand "
        "occludes an untouched object are not motion) | false: the parsed poses as they are",
    )
    reference_join_seconds: float = Field(
        0.4, ge=0.0, description="s over which the held reference joins the parse's motion after the lift's onset"
    )
    noslip_iterations: int = Field(
        10, ge=0, description="MuJoCo noslip solver passes: held objects do not creep out of the grip"
    )
    wrist_ramp: bool = Field(
        True,
        description="the wrist target ramps linearly from the last control step's to this one's over the period (as "
        "an arm controller interpolates set points; the arm's twin follows the same ramp) | false: it jumps",
    )
    hand_stroke_s: float = Field(
        0.8,
        ge=0.0,
        le=5.0,
        description="s, a full actuator stroke: each hand actuator's target moves toward the command at most this "
        "fast (the RH56's 0.8 s at SPEED_SET 1000, ASSETS.md; the twin's hand too) | 0: the targets jump",
    )
    wrist_kp_pos: float = Field(800.0, gt=0.0, description="N/m, wrist PD position gain (floating wrist actuators)")
    wrist_kv_pos: float = Field(60.0, ge=0.0, description="N s/m, wrist PD position damping")
    wrist_kp_rot: float = Field(40.0, gt=0.0, description="N m/rad, wrist PD rotation gain")
    wrist_kv_rot: float = Field(2.0, ge=0.0, description="N m s/rad, wrist PD rotation damping")
    wrist_force: float = Field(80.0, gt=0.0, description="N, wrist PD force limit")
    wrist_torque: float = Field(8.0, gt=0.0, description="N m, wrist PD torque limit")
    residual_wrist_pos: float = Field(0.02, gt=0.0, description="m per unit of residual action")
    residual_wrist_rot: float = Field(0.15, gt=0.0, description="rad per unit of residual action")
    residual_joints: float = Field(0.3, gt=0.0, description="rad per unit of residual action")
    x_range: Range = Field((-0.03, 0.03), description="m, random initial object x offset (the anchor moves with it)")
    y_range: Range = Field((-0.03, 0.03), description="m, random initial object y offset")
    yaw_range_deg: Range = Field((-20.0, 20.0), description="random initial object yaw offset")
    terminate_on_failure: bool = Field(
        True, description="training episodes end at the first step failing a success criterion"
    )
    randomize: RandomizeConfig = Field(RandomizeConfig(), description="what each trial draws beyond the object's pose")
    anchor: AnchorConfig = Field(AnchorConfig(), description="grasp closure of the anchor")
    reward: RewardConfig = Field(RewardConfig(), description="the paper's four reward terms")
    success: SuccessConfig = Field(SuccessConfig(), description="the paper's success criteria")

    @model_validator(mode="before")
    @classmethod
    def _old_action_space_names(cls, data):
        if isinstance(data, dict) and data.get("action_space") in ACTION_SPACE_ALIASES:
            data = {**data, "action_space": ACTION_SPACE_ALIASES[data["action_space"]]}
        return data

    @model_validator(mode="after")
    def _ranges(self) -> ControlConfig:
        for name in ("x_range", "y_range", "yaw_range_deg"):
            check_range(name, getattr(self, name))
        return self


class PolicyConfig(_Config):
    """Stage 7: PPO (stable-baselines3) on vectorized grasping environments."""

    mode: Literal["residual", "absolute"] = Field(
        "residual",
        description=(
            'residual | absolute (the paper\'s "No Residual": the policy outputs the targets, no anchor added); '
            "the per-object flow trains one policy per variant in evaluate.variants and sets this"
        ),
    )
    keep_best: bool = Field(True, description="keep the best checkpoint, not the last (gen2real.control.train)")
    validation_trials: int = Field(
        16, ge=0, description="best = on these deterministic trials (own seed); 0: on training success"
    )
    validation_every: int = Field(10_240, ge=1, description="environment steps between validations")
    best_window: int = Field(
        100, ge=1, description="episodes the training success rate is taken over (validation_trials 0)"
    )
    total_timesteps: int = Field(100_000, ge=1, description="environment steps of training")
    n_envs: int = Field(2, ge=1, le=64, description="worker processes (subproc) or in-process environments (dummy)")
    vec_env: Literal["subproc", "dummy"] = Field("subproc", description="subproc | dummy (SB3 vectorized environment)")
    n_steps: int = Field(512, ge=8, description="steps per environment per rollout")
    batch_size: int = Field(256, ge=8, description="PPO minibatch size")
    n_epochs: int = Field(10, ge=1, description="PPO epochs per rollout")
    learning_rate: float = Field(
        3e-4, gt=0.0, description="initial learning rate (1e-3 collapsed a residual on a marginal anchor to 0 % and "
        "kept it there; 3e-4 took the same chef can and mustard tasks to 100 % validation success)",
    )  # fmt: skip
    learning_rate_final: float | None = Field(
        3e-5, gt=0.0, description="linear decay to this by the end of the run (null: constant)"
    )
    gamma: float = Field(0.98, gt=0.0, le=1.0, description="discount factor")
    gae_lambda: float = Field(0.95, gt=0.0, le=1.0, description="GAE lambda")
    clip_range: float = Field(0.2, gt=0.0, description="PPO clip range")
    ent_coef: float = Field(0.0, ge=0.0, description="entropy coefficient")
    target_kl: float | None = Field(0.05, description="stop an update's epochs early past this KL (null: never)")
    log_std_init: float = Field(-2.0, description="initial log std of the actions: exp(-2) = 0.14 of a unit action")
    net_arch: tuple[int, ...] = Field((256, 256), description="hidden layer sizes of the policy and value networks")


class EvaluateConfig(_Config):
    """Stage 8: randomized trials of each variant under the success criteria."""

    trials: int = Field(200, ge=1, description="randomized trials per variant")
    n_envs: int = Field(2, ge=1, le=64, description="worker processes")
    variants: tuple[Literal["residual", "replay", "absolute"], ...] = Field(
        ("residual", "replay", "absolute"),
        description='residual (residual PPO) | replay (the anchor replayed) | absolute (the paper\'s "No Residual")',
    )
    record_rollouts: int = Field(3, ge=0, le=20, description="trials per variant recorded into rollouts.mcap")
    seed_offset: int = Field(100_000, description="added to trial seeds: evaluation never reuses a training seed")
    strengths: tuple[Literal["none", "default", "strong"], ...] = Field(
        ("none", "default", "strong"),
        description="control.randomize's strengths each variant is evaluated at, on the same trials: none (the "
        "nominal world), default (as configured, the report's success rate), strong (twice as wide)",
    )
    strength_trials: int | None = Field(
        100, ge=1, description="trials per variant at each strength other than default (null: trials); half the "
        "default's 200 keeps the evaluation at twice its cost for three strengths"
    )  # fmt: skip

    @model_validator(mode="after")
    def _default_strength(self) -> EvaluateConfig:
        if "default" not in self.strengths:
            raise ValueError("evaluate.strengths must include default: the report's success rate is taken there")
        if len(set(self.strengths)) != len(self.strengths):
            raise ValueError(f"evaluate.strengths lists a strength twice: {self.strengths}")
        return self


class FanoutConfig(_Config):
    """How a stage's independent pieces run: the evaluation's trial chunks, a PIOM dataset's
    sequences, the ablation's runs. Never part of a cache key: a result does not depend on where
    it was computed (each piece draws from its own seed)."""

    runner: Literal["dask", "pool"] = Field(
        "dask",
        description="dask: prefect-dask's DaskTaskRunner, each piece a Prefect task run on a Dask cluster (a local "
        "one, or the scheduler at fanout.address) | pool: a multiprocessing pool of the stage's process, no task runs",
    )
    address: str | None = Field(
        None,
        description="a running Dask scheduler, e.g. tcp://10.0.0.5:8786, whose workers run this checkout and see the "
        "same store and GEN2REAL_HOME paths; null: a local cluster of this machine for each fan-out",
    )


class ServerConfig(_Config):
    """The persistent Prefect server of ``gen2real server start`` (flows/server.py)."""

    host: str = Field("127.0.0.1", description="address it listens on")
    port: int = Field(4200, ge=1, le=65535, description="its port (the UI at http://host:port)")
    database_url: str | None = Field(
        None,
        description="SQLAlchemy URL of its database, e.g. postgresql+asyncpg://user:pw@host:5432/prefect; "
        "null: SQLite under GEN2REAL_HOME/prefect",
    )
    ui: bool = Field(True, description="serve the Prefect UI")


class NightlyConfig(_Config):
    """The scheduled nightly evaluation over many objects (flows/nightly.py)."""

    cron: str = Field("0 2 * * *", description="when the gen2real-nightly deployment runs (cron, 5 fields)")
    timezone: str = Field("UTC", description="the cron's time zone (IANA name)")
    objects: tuple[str, ...] = Field(
        (), description="the objects, one flow run each; empty: the paper's six (configs/objects.yaml)"
    )
    profile: str = Field("default", description="the profile of each object's run")
    overrides: tuple[str, ...] = Field((), description="config overrides of each object's run (key=value)")
    success_drop_points: float = Field(
        10.0, ge=0.0, description="a regression: success down more than this many points against the last night"
    )
    wall_time_factor: float = Field(
        1.5, gt=1.0, description="a regression: a stage's wall time up more than this factor against the last night"
    )
    min_stage_seconds: float = Field(
        5.0, ge=0.0, description="stages faster than this on both nights are not checked for wall time"
    )
    webhook_url: str | None = Field(None, description="POSTed a JSON summary of every regression (Slack-style)")
    work_pool: str | None = Field(
        None,
        description="run each object as a gen2real-object deployment run on this work pool (workers pick them up); "
        "null: in the nightly's own process, one after another",
    )


#: the safety layer's defaults (gen2real/rollout/safety.py): a configuration may only tighten them
SAFETY_DEFAULTS = {
    "tcp_box_min": (-0.85, -0.85, 0.0),
    "tcp_box_max": (0.85, 0.85, 0.9),
    "tcp_speed": 1.0,
    "tcp_acceleration": 20.0,
    "joint_speed_fraction": 1.0,
    "max_joint_step": 0.0075,
    "hand_force": 1000,
    "watchdog_s": 0.1,
}


class SafetyConfig(_Config):
    """The rollout's safety layer, between every command and every backend (the sim twin too).
    Every check always runs; these limits may only be tightened from their defaults."""

    tcp_box_min: tuple[float, float, float] = Field(
        SAFETY_DEFAULTS["tcp_box_min"], description="m, the TCP's workspace box, its low corner in the arm's base frame"
    )
    tcp_box_max: tuple[float, float, float] = Field(
        SAFETY_DEFAULTS["tcp_box_max"], description="m, the workspace box's high corner (base frame)"
    )
    tcp_speed: float = Field(SAFETY_DEFAULTS["tcp_speed"], gt=0.0, description="m/s, the TCP's top speed")
    tcp_acceleration: float = Field(
        SAFETY_DEFAULTS["tcp_acceleration"], gt=0.0, description="m/s^2, the TCP's top acceleration"
    )
    joint_speed_fraction: float = Field(
        SAFETY_DEFAULTS["joint_speed_fraction"], gt=0.0, description="of each joint's rated top speed (UR5e: 180 deg/s)"
    )
    max_joint_step: float = Field(
        SAFETY_DEFAULTS["max_joint_step"], gt=0.0, description="rad, the most any joint may move in one servo cycle"
    )
    hand_force: int = Field(
        SAFETY_DEFAULTS["hand_force"], gt=0, description="the hand's FORCE_ACT (0-1000 units, per finger) it stops at"
    )
    watchdog_s: float = Field(
        SAFETY_DEFAULTS["watchdog_s"], gt=0.0, description="s without a fresh command before the watchdog stops the arm"
    )

    @model_validator(mode="after")
    def _only_tighter(self) -> SafetyConfig:
        d = SAFETY_DEFAULTS
        lo, hi = self.tcp_box_min, self.tcp_box_max
        if any(a < b for a, b in zip(lo, d["tcp_box_min"], strict=True)) or any(
            a > b for a, b in zip(hi, d["tcp_box_max"], strict=True)
        ):
            raise ValueError(f"the workspace box may only shrink inside {d['tcp_box_min']} .. {d['tcp_box_max']}")
        if any(a >= b for a, b in zip(lo, hi, strict=True)):
            raise ValueError(f"tcp_box_min {lo} must be below tcp_box_max {hi} on every axis")
        for name in ("tcp_speed", "tcp_acceleration", "joint_speed_fraction", "max_joint_step", "hand_force",
                     "watchdog_s"):  # fmt: skip
            if getattr(self, name) > d[name]:
                raise ValueError(f"safety.{name}={getattr(self, name)} is looser than its default {d[name]}: "
                                 "limits may only be tightened")  # fmt: skip
        return self


class HardwareConfig(_Config):
    """The real robot (``rollout.backend=hardware``): a UR5e over RTDE and the Inspire RH56 over Modbus."""

    arm_host: str = Field("192.168.1.102", description="the UR controller's address (RTDE 30004, dashboard 29999)")
    rtde_frequency: float = Field(500.0, gt=0.0, le=500.0, description="Hz, RTDE's rate (the e-Series: 500)")
    servo_lookahead_s: float = Field(0.1, ge=0.03, le=0.2, description="s, servoJ's lookahead time")
    servo_gain: float = Field(300.0, ge=100.0, le=2000.0, description="servoJ's proportional gain")
    hand_transport: Literal["tcp", "rtu"] = Field("tcp", description="tcp: Modbus TCP (the DFTP) | rtu: RS485 serial")
    hand_host: str = Field("192.168.11.210", description="the hand's Modbus TCP address")
    hand_port: int = Field(6000, ge=1, le=65535, description="the hand's Modbus TCP port")
    hand_serial: str = Field("/dev/ttyUSB0", description="the hand's RS485 adapter (rtu)")
    hand_baud: int = Field(115200, description="the RS485 baud rate (rtu)")
    hand_device_id: int = Field(1, ge=1, le=247, description="the hand's Modbus unit id (HAND_ID)")
    hand_speed: int = Field(1000, ge=1, le=1000, description="SPEED_SET of every finger (1000: 0.8 s a full stroke)")
    hand_force_set: int = Field(
        800, ge=1, le=1000, description="FORCE_SET of every finger (the hand stops closing there; the twin's hand too)"
    )
    T_base_camera: tuple[float, float, float, float, float, float] | None = Field(
        None,
        description="hand-eye calibration: the camera in the arm's base frame (x y z m, roll pitch yaw deg, extrinsic "
        "xyz); set, it places the base in the world through the scene's camera (rollout.base_T_world is then unused)",
    )


class RolloutConfig(_Config):
    """Stage 9: the trained policy on a UR5e with the hand on its flange, in the sim twin or on hardware."""

    backend: Literal["sim-twin", "hardware"] = Field(
        "sim-twin", description="sim-twin: the arm, hand, table and object in MuJoCo | hardware: the real UR5e + RH56"
    )
    execute: bool = Field(
        False,
        description="hardware: send the commands (gen2real rollout --execute, after its confirmation); false: a dry "
        "run, every command computed, checked and logged against the sim twin, nothing sent",
    )
    execution_id: str | None = Field(
        None,
        description="set by gen2real rollout --execute with its confirmation: each execution on hardware is its own "
        "artifact (never a cache hit); execute needs it",
    )
    variants: tuple[Literal["residual", "replay", "absolute"], ...] = Field(
        ("residual", "replay"),
        description="the policies rolled out (each needs its trained policy; replay needs none); hardware rolls out "
        "the first",
    )
    trials: int = Field(40, ge=1, description="randomized trials per variant (sim twin)")
    wrist: Literal["compliant", "interpolate"] = Field(
        "compliant",
        description="how the policy's wrist target reaches the arm at 500 Hz: compliant (the flange follows the "
        "target through the lag of the training's wrist gains, and the hand hangs from it on a mount applying the "
        "training's wrist PD law, as an admittance controller on a force-torque sensor would: the compliance the "
        "policy learned with) | interpolate (linear / slerp from the last target, the hand rigidly mounted)",
    )
    object_source: Literal["sim", "tracker"] = Field(
        "sim",
        description="where the policy's object pose comes from: sim (the simulator's state) | tracker (the project's "
        "object tracker on the twin's rendered RGB-D, closed loop on perception)",
    )
    base_T_world: tuple[float, float, float, float, float, float] = Field(
        (-0.65, 0.0, 0.0, 0.0, 0.0, 180.0),
        description="the arm's base in the world (x y z m, roll pitch yaw deg, extrinsic xyz); the table top is z = 0",
    )
    base_tolerance_m: float = Field(
        0.003, ge=0.0, le=0.05, description="m, the base calibration's error, drawn per trial"
    )
    base_tolerance_deg: float = Field(0.3, ge=0.0, le=5.0, description="deg, the base calibration's rotation error")
    mount: tuple[float, float, float, float, float, float] = Field(
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        description="the hand's wrist frame on the arm's flange (x y z m, roll pitch yaw deg): the adapter plate",
    )
    home_q: tuple[float, float, float, float, float, float] = Field(
        (0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0),
        description="rad, the arm's joints where every reachability solve starts (elbow up, tool down)",
    )
    record_rollouts: int = Field(
        2, ge=0, le=20, description="trials per variant recorded whole in the RolloutLog's MCAP"
    )
    seed_offset: int = Field(200_000, description="added to trial seeds: the twin's trials are not evaluate's")
    safety: SafetyConfig = Field(SafetyConfig(), description="the safety layer's limits (only tighter than defaults)")
    hardware: HardwareConfig = Field(HardwareConfig(), description="the real robot's addresses and settings")

    @model_validator(mode="after")
    def _execute(self) -> RolloutConfig:
        if self.execute and self.backend != "hardware":
            raise ValueError("rollout.execute sends commands to hardware: it needs rollout.backend=hardware")
        if self.execute and not self.execution_id:
            raise ValueError("rollout.execute is set only by gen2real rollout --execute, after its confirmation")
        if not self.variants:
            raise ValueError("rollout.variants names no policy")
        return self


class Gen2RealConfig(_Config):
    """The whole configuration of one per-object run."""

    demo_source: Literal["ground_truth", "ground_truth_clean", "parsed"] = Field(
        "parsed",
        description=(
            "where retargeting takes the human trajectory from: parsed (stages 3-4: the hand and object parsed "
            "from the video and aligned in the world), ground_truth (the GroundTruth hand as rendered, defects "
            "included; an evaluation mode) or ground_truth_clean (the demonstrator's plan, before defects)"
        ),
    )
    store: StoreConfig = Field(StoreConfig(), description="the artifact store")
    collision: CollisionConfig = Field(CollisionConfig(), description="collision geometry of the object mesh")
    scene: SceneConfig = Field(SceneConfig(), description="stage 0: the object on a table and the first RGB-D frame")
    video: VideoConfig = Field(VideoConfig(), description="stage 1: the hand-object video")
    depth: DepthConfig = Field(DepthConfig(), description="stage 2: metric depth for every video frame")
    parse: ParseConfig = Field(ParseConfig(), description="stage 3: the hand and the object parsed from the video")
    align: AlignConfig = Field(AlignConfig(), description="stage 4: hand and object in the world frame")
    piom: PIOMConfig = Field(PIOMConfig(), description="stage 5: the parsed trajectory refined by PIOM")
    retarget: RetargetConfig = Field(RetargetConfig(), description="stage 6: the human hand retargeted to the robot")
    control: ControlConfig = Field(ControlConfig(), description="the MuJoCo grasping environment (stages 7 and 8)")
    policy: PolicyConfig = Field(PolicyConfig(), description="stage 7: residual PPO")
    evaluate: EvaluateConfig = Field(EvaluateConfig(), description="stage 8: randomized trials of each variant")
    rollout: RolloutConfig = Field(
        RolloutConfig(), description="stage 9: the policy on a UR5e + the hand (twin or real)"
    )
    fanout: FanoutConfig = Field(FanoutConfig(), description="where independent pieces of a stage run (Dask or a pool)")
    server: ServerConfig = Field(ServerConfig(), description="the persistent Prefect server (gen2real server)")
    nightly: NightlyConfig = Field(NightlyConfig(), description="the scheduled nightly evaluation (gen2real nightly)")
