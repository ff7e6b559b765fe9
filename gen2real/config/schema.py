"""Configuration records. Every model forbids unknown keys and is immutable.

Units: metres, seconds, degrees where the field name ends in ``_deg``.
"""

from __future__ import annotations

import hashlib
import json
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator


class _Config(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)

    def canonical_json(self) -> str:
        """Key-sorted, whitespace-free JSON: the form that enters cache keys."""
        return json.dumps(self.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))

    def digest(self) -> str:
        """SHA-256 of :meth:`canonical_json`."""
        return hashlib.sha256(self.canonical_json().encode()).hexdigest()


Range = tuple[float, float]


def _check_range(name: str, r: Range) -> None:
    if r[0] > r[1]:
        raise ValueError(f"{name}: lower bound {r[0]} exceeds upper bound {r[1]}")


class StoreConfig(_Config):
    root: str | None = None
    """fsspec URL of the artifact store; ``None`` means ``<GEN2REAL_HOME>/store``."""


class CollisionConfig(_Config):
    """Convex decomposition of an object mesh (CoACD, Wei et al. 2022)."""

    method: Literal["coacd", "convex_hull"] = "coacd"
    target_faces: int = Field(1500, ge=100)
    threshold: float = Field(0.05, gt=0.0, le=1.0)
    max_convex_hull: int = Field(16, ge=-1)
    preprocess_mode: Literal["on", "off", "auto"] = "off"
    resolution: int = Field(2000, ge=100)
    mcts_iterations: int = Field(150, ge=10)
    seed: int = 0


class TableConfig(_Config):
    size: tuple[float, float] = (0.8, 0.6)
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    rgba: tuple[float, float, float, float] = (0.42, 0.45, 0.5, 1.0)


class ObjectLookConfig(_Config):
    rgba: tuple[float, float, float, float] = (0.85, 0.85, 0.82, 1.0)
    density: float = Field(500.0, gt=0.0)
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)


class PlacementConfig(_Config):
    x_range: Range = (-0.06, 0.06)
    y_range: Range = (-0.06, 0.06)
    yaw_range_deg: Range = (-180.0, 180.0)
    drop_height: float = Field(0.002, ge=0.0, le=0.1)

    @model_validator(mode="after")
    def _ranges(self) -> PlacementConfig:
        for name in ("x_range", "y_range", "yaw_range_deg"):
            _check_range(name, getattr(self, name))
        return self


class CameraConfig(_Config):
    """A pinhole camera looking at ``look_at`` from a spherical offset."""

    width: int = Field(320, ge=16, le=4096)
    height: int = Field(240, ge=16, le=4096)
    fovy_deg: float = Field(50.0, gt=1.0, lt=170.0)
    distance: float = Field(0.45, gt=0.05)
    elevation_deg: float = Field(45.0, gt=-89.0, lt=89.9)
    azimuth_deg: float = 180.0
    look_at: tuple[float, float, float] = (0.0, 0.0, 0.05)
    znear: float = Field(0.05, gt=0.0)
    zfar: float = Field(3.0, gt=0.0)
    # "object": aim at the placed object and back off (never nearer than ``distance``) until it
    # and ``headroom_m`` above it (the hand over a top grasp) fit inside the image with
    # ``margin`` of each side to spare, as one frames a photo; "fixed": ``look_at`` / ``distance``.
    framing: Literal["object", "fixed"] = "object"
    headroom_m: float = Field(0.12, ge=0.0)
    margin: float = Field(0.08, ge=0.0, lt=0.5)
    max_distance: float = Field(1.5, gt=0.05)

    @model_validator(mode="after")
    def _clip(self) -> CameraConfig:
        if self.znear >= self.zfar:
            raise ValueError(f"znear ({self.znear}) must be below zfar ({self.zfar})")
        if self.max_distance < self.distance:
            raise ValueError(f"max_distance ({self.max_distance}) must not be below distance ({self.distance})")
        return self


class RenderConfig(_Config):
    shadows: bool = False
    reflections: bool = False
    skybox: bool = False


class PropConfig(_Config):
    """A static, visual-only shape standing on the table (no collision): the background
    structure any real scene has, which camera-motion estimation needs (a bare table top is a
    plane, along which registration slides)."""

    shape: Literal["box", "cylinder"] = "box"
    xy: tuple[float, float] = (-0.3, 0.2)  # m, centre on the table top
    size: tuple[float, float, float] = (0.05, 0.04, 0.07)  # box: half extents; cylinder: (radius, -, half height)
    yaw_deg: float = 0.0
    rgba: tuple[float, float, float, float] = (0.25, 0.35, 0.6, 1.0)


_DEFAULT_PROPS = (
    PropConfig(shape="box", xy=(-0.30, 0.20), size=(0.05, 0.04, 0.07), yaw_deg=20.0, rgba=(0.25, 0.35, 0.6, 1.0)),
    PropConfig(shape="cylinder", xy=(-0.32, -0.18), size=(0.04, 0.0, 0.09), rgba=(0.3, 0.5, 0.35, 1.0)),
    PropConfig(shape="box", xy=(-0.15, 0.26), size=(0.06, 0.03, 0.03), yaw_deg=-35.0, rgba=(0.45, 0.4, 0.55, 1.0)),
)


class SceneConfig(_Config):
    """Stage 0: the object on a table and the first RGB-D frame."""

    backend: Literal["mujoco"] = "mujoco"
    timestep: float = Field(0.002, gt=0.0, le=0.02)
    settle_seconds: float = Field(0.6, ge=0.0, le=10.0)
    table: TableConfig = TableConfig()
    object: ObjectLookConfig = ObjectLookConfig()
    placement: PlacementConfig = PlacementConfig()
    camera: CameraConfig = CameraConfig()
    render: RenderConfig = RenderConfig()
    props: tuple[PropConfig, ...] = _DEFAULT_PROPS


class GraspConfig(_Config):
    """Human grasp synthesis (gen2real/demo/grasp.py)."""

    restarts: int = Field(16, ge=1, le=256)
    iterations: int = Field(300, ge=1)
    lr: float = Field(0.01, gt=0.0)
    max_part_points: int = Field(1200, ge=50)
    contact_tolerance: float = Field(0.005, gt=0.0)
    max_penetration: float = Field(0.005, gt=0.0)


class DefectsConfig(_Config):
    """The defects of generated video, added by the synthetic demonstrator (each 0 = off)."""

    hand_jitter_m: float = Field(0.004, ge=0.0)
    hand_jitter_rad: float = Field(0.03, ge=0.0)
    penetration_m: float = Field(0.006, ge=0.0)
    object_position_drift_m: float = Field(0.015, ge=0.0)
    object_scale_drift: float = Field(0.04, ge=0.0, le=0.5)
    camera_drift_m: float = Field(0.01, ge=0.0)
    camera_drift_deg: float = Field(1.0, ge=0.0)
    flicker: float = Field(0.04, ge=0.0, le=0.5)


class KlingConfig(_Config):
    """Kling AI image-to-video API (keys from KLING_ACCESS_KEY / KLING_SECRET_KEY)."""

    api_base: str = "https://api-singapore.klingai.com"
    model_name: str = "kling-v2-1"
    mode: Literal["std", "pro"] = "std"
    duration: Literal["5", "10"] = "5"
    poll_interval: float = Field(5.0, gt=0.0)
    timeout: float = Field(900.0, gt=0.0)


class VideoConfig(_Config):
    """Stage 1: the hand-object video (``synthetic`` demonstrator or the ``kling`` API)."""

    backend: Literal["synthetic", "kling"] = "synthetic"
    fps: float = Field(15.0, gt=0.0, le=60.0)
    duration: float = Field(4.0, ge=1.0, le=10.0)
    phases: tuple[float, float, float] = (0.35, 0.5, 0.7)
    approach_distance: float = Field(0.12, ge=0.0)
    lift_height: float = Field(0.10, ge=0.0)
    hand_points: int = Field(778, ge=64)
    grasp: GraspConfig = GraspConfig()
    defects: DefectsConfig = DefectsConfig()
    kling: KlingConfig = KlingConfig()

    @model_validator(mode="after")
    def _phases(self) -> VideoConfig:
        a, b, c = self.phases
        if not 0.0 < a < b < c < 1.0:
            raise ValueError(f"phases must be increasing fractions in (0, 1), got {self.phases}")
        return self


class MonoSimConfig(_Config):
    """How the ``mono-sim`` backend degrades rendered depth like a monocular video-depth network."""

    scale_range: Range = (0.5, 2.0)
    shift_range: Range = (-0.2, 0.2)
    blur_px: float = Field(1.5, ge=0.0)
    noise: float = Field(0.01, ge=0.0)
    flicker: float = Field(0.03, ge=0.0, le=0.5)


class DepthAlignConfig(_Config):
    """Global scale alignment to the Scene's first depth frame, then per-frame refinement."""

    robust_loss: Literal["linear", "huber", "soft_l1", "cauchy"] = "soft_l1"
    f_scale: float = Field(0.01, gt=0.0)
    per_frame: bool = True
    max_pixels: int = Field(20000, ge=100)
    motion_aware: bool = True  # per-frame fit with the camera's motion (needs the intrinsics), else pixelwise
    motion_pixels: int = Field(6000, ge=100)
    motion_smooth_px: float = Field(2.0, ge=0.0)  # Gaussian sigma on both depths before the motion-aware fit
    motion_rounds: int = Field(6, ge=1)  # association rounds of the motion-aware fit
    motion_gate_m: Range = (0.05, 0.01)  # its point-to-plane gate, first round to last


class DepthConfig(_Config):
    """Stage 2: metric depth for every video frame."""

    backend: Literal["mono-sim", "network"] = "mono-sim"
    weights_path: str | None = None
    mono_sim: MonoSimConfig = MonoSimConfig()
    align: DepthAlignConfig = DepthAlignConfig()


class AdapterConfig(_Config):
    """Where a network backend runs: a local HTTP service (``service_url``) or a local checkout
    with its weights (``weights_path``). Neither set: the backend fails at once, saying so."""

    service_url: str | None = None
    weights_path: str | None = None
    timeout: float = Field(60.0, gt=0.0)  # s per request


class ObjectParseConfig(_Config):
    """Object parsing (gen2real/perception/object_track.py): mesh registration and tracking."""

    backend: Literal["register", "foundationpose"] = "register"
    model_points: int = Field(3000, ge=100)  # mesh surface samples
    voxel: float = Field(0.005, gt=0.0)  # m, FPFH / RANSAC resolution
    inlier_m: float = Field(0.005, gt=0.0)  # an observed point this close to the mesh is explained
    free_space_m: float = Field(0.01, gt=0.0)  # a mesh point this far in front of the depth floats in free space
    free_space_weight: float = Field(2.0, ge=0.0)
    global_restarts: int = Field(6, ge=1)  # RANSAC seeds of a global registration
    ransac_iterations: int = Field(100_000, ge=100)
    icp_thresholds: tuple[float, ...] = (0.02, 0.01, 0.005)  # m, coarse to fine
    gate_m: float = Field(0.02, gt=0.0)  # observed points farther from the last pose's mesh are dropped
    refit_fitness: float = Field(0.7, ge=0.0, le=1.0)  # below: re-register globally
    min_fitness: float = Field(0.5, ge=0.0, le=1.0)  # below: the frame is invalid
    min_points: int = Field(40, ge=3)
    max_jump_m: float = Field(0.05, gt=0.0)  # per frame, else invalid
    max_jump_deg: float = Field(30.0, gt=0.0)
    min_height: float = Field(0.008, ge=0.0)  # m above the table to be an object pixel
    min_iou: float = Field(0.75, ge=0.0, le=1.0)  # first frame: segment vs posed-mesh silhouette overlap
    off_centre_weight: float = Field(1.0, ge=0.0)  # first frame: prefer the component the view is framed on
    foundationpose: AdapterConfig = AdapterConfig()


class HandParseConfig(_Config):
    """Hand parsing (gen2real/perception/hand_fit.py): the hand model fitted to the depth."""

    backend: Literal["fit", "hamer"] = "fit"
    points: int = Field(300, ge=50)  # skin points of the fitted model
    max_observed: int = Field(600, ge=50)  # observed hand points per frame
    init_candidates: int = Field(24, ge=1, le=48)
    init_iterations: int = Field(60, ge=1)
    init_keep: int = Field(4, ge=1)
    refine_iterations: int = Field(300, ge=1)
    track_iterations: int = Field(100, ge=1)
    lr: float = Field(0.02, gt=0.0)
    stop_window: int = Field(10, ge=0)  # tracking: every this many steps, stop once the loss fell < stop_tol (0: off)
    stop_tol: float = Field(0.01, ge=0.0)
    chamfer_weight: float = Field(1.0, ge=0.0)
    reverse_weight: float = Field(0.3, ge=0.0)
    silhouette_weight: float = Field(0.5, ge=0.0)
    penetration_weight: float = Field(1.0, ge=0.0)  # skin inside the tracked object (its posed mesh samples)
    surface_points: int = Field(800, ge=10)  # object surface samples of the penetration term
    limit_weight: float = Field(1.0, ge=0.0)
    temporal_weight: float = Field(0.05, ge=0.0)
    wrist_temporal_weight: float = Field(1.0, ge=0.0)
    clip_m: float = Field(0.02, gt=0.0)
    min_pixels: int = Field(30, ge=1)  # fewer hand pixels: no hand in the frame
    max_residual_m: float = Field(0.012, gt=0.0)  # mean observed-to-skin distance of a valid fit
    residual_scale_m: float = Field(0.004, gt=0.0)  # confidence = exp(-residual / this)
    refit_residual_m: float = Field(0.008, gt=0.0)  # a tracked fit worse than this restarts
    # every this many tracked frames the initialisation runs again, and its fit replaces the
    # tracked one where it explains the frame better (0: off). Off by default: measured at 10,
    # the banana's palm-up hand (defects off) was mended, 54.4 -> 14.5 mm, but during a grasp
    # the fingers behind the object leave a wrong fit the lower loss: cracker box 31.6 -> 53.5,
    # bleach cleanser 14.8 -> 32.5 mm (defects on)
    reinit_every: int = Field(0, ge=0)
    backward_pass: bool = True  # also track each frame backward from its successor; keep the better fit
    init_flexion: float = Field(0.1, ge=0.0, le=1.0)
    fit_scale: bool = False  # fit the hand's scale on the first frame (biased from one view: 0.92 on a unit hand)
    hamer: AdapterConfig = AdapterConfig()


class ParseConfig(_Config):
    """Stage 3: the hand and the object parsed from the video and its depth."""

    hand: HandParseConfig = HandParseConfig()
    object: ObjectParseConfig = ObjectParseConfig()


class CameraMotionConfig(_Config):
    """KISS-ICP on the static background (gen2real/perception/camera_motion.py)."""

    mode: Literal["keyframe", "odometry"] = "keyframe"
    voxel_size: float = Field(0.005, gt=0.0)
    max_range: float = Field(3.0, gt=0.0)
    min_range: float = Field(0.05, ge=0.0)
    schedule: tuple[tuple[float, float], ...] = ((0.03, 0.01), (0.01, 0.003), (0.005, 0.0015))
    max_iterations: int = Field(100, ge=1)
    initial_threshold: float = Field(0.02, gt=0.0)
    min_motion_th: float = Field(0.001, ge=0.0)
    constant_velocity: bool = False
    max_points: int = Field(6000, ge=100)
    normal_bins: int = Field(4, ge=1)
    min_points: int = Field(200, ge=10)
    mask_dilation_px: int = Field(4, ge=0)  # hand and object masks grown by this before they are cut out
    smooth_px: float = Field(1.0, ge=0.0)  # Gaussian sigma on the background depth (a network's pixel noise)
    refine: Literal["gicp", "none"] = "gicp"  # generalized ICP of each frame onto the first (open3d)
    refine_voxel: float = Field(0.006, gt=0.0)
    refine_thresholds: tuple[float, ...] = (0.01, 0.005)
    refine_points: int = Field(4000, ge=100)  # source points per GICP refinement (random subset)


class AlignConfig(_Config):
    """Stage 4: hand ICP refinement, camera motion removed, everything in the world frame."""

    hand_icp: bool = True  # rigid ICP of the fitted hand onto its depth cloud (the paper's step)
    hand_icp_threshold: float = Field(0.01, gt=0.0)  # m, correspondence distance
    camera: CameraMotionConfig = CameraMotionConfig()
    cloud_points: int = Field(1500, ge=10)  # points per frame kept for the hand and object clouds


class RetargetConfig(_Config):
    """Stage 6: kinematic retargeting of the human hand trajectory to the robot hand
    (objective and solver: :mod:`gen2real.retarget.optimizer`)."""

    method: Literal["optimize", "copy"] = "optimize"
    """``copy`` is the paper's "No Retargeting": joint map and wrist copied, no optimization."""
    robot: str = "inspire_right"
    scale: float | Literal["auto"] = 1.0
    orientation_weight: float = Field(0.05, ge=0.0)
    joint_weight: float = Field(0.005, ge=0.0)
    shape_weight: float = Field(0.5, ge=0.0)  # sqrt(λk): finger-shape keypoints against fingertips
    smooth_weight: float = Field(0.02, ge=0.0)
    iterations: int = Field(25, ge=1)
    restarts: int = Field(1, ge=0)
    tolerance: float = Field(0.002, gt=0.0)
    render_frames: int = Field(4, ge=0, le=12)

    @model_validator(mode="after")
    def _scale(self) -> RetargetConfig:
        if self.scale != "auto" and not 0.2 <= float(self.scale) <= 5.0:
            raise ValueError(f"scale must be 'auto' or in [0.2, 5], got {self.scale}")
        return self


class RewardConfig(_Config):
    """The paper's four reward terms: weights λ and each term's error scales (exp(-k·error))."""

    object_weight: float = Field(1.0, ge=0.0)
    wrist_weight: float = Field(0.3, ge=0.0)
    finger_weight: float = Field(0.3, ge=0.0)
    contact_weight: float = Field(0.3, ge=0.0)
    object_pos_scale: float = Field(40.0, gt=0.0)  # per metre
    object_rot_scale: float = Field(2.0, gt=0.0)  # per radian
    object_vel_scale: float = Field(2.0, ge=0.0)  # per (m/s)
    wrist_pos_scale: float = Field(30.0, gt=0.0)
    wrist_rot_scale: float = Field(2.0, gt=0.0)
    wrist_vel_scale: float = Field(1.0, ge=0.0)
    joint_scale: float = Field(3.0, gt=0.0)  # per radian of mean joint error
    joint_vel_scale: float = Field(0.1, ge=0.0)
    contact_force_threshold: float = Field(0.2, ge=0.0)  # N for a fingertip to count in contact


class SuccessConfig(_Config):
    """The paper's success criteria (every control step of a trial must meet all four)."""

    rotation_deg: float = Field(30.0, gt=0.0)
    translation_m: float = Field(0.03, gt=0.0)
    joint_position_m: float = Field(0.08, gt=0.0)
    fingertip_position_m: float = Field(0.06, gt=0.0)


class AnchorConfig(_Config):
    """Grasp closure of the anchor (:mod:`gen2real.control.anchor`)."""

    closure: bool = True  # false: the anchor is the retargeted trajectory itself (the paper's)
    lift_threshold: float = Field(0.005, gt=0.0)  # m the object reference rises to count as lifted
    grasp_lead_seconds: float = Field(0.1, ge=0.0)  # the grasp frame, before the lift
    close_seconds: float = Field(0.8, gt=0.0)  # approach, then closing, before the grasp frame
    palm_margin: float = Field(0.004, ge=0.0)  # m left between palm and object after the approach
    approach_max: float = Field(0.05, ge=0.0)  # m, the furthest the wrist moves toward the object
    squeeze: float = Field(0.25, ge=0.0)  # rad past first contact: the grip
    contact_tolerance: float = Field(0.001, ge=0.0)  # m, a link this close touches
    table_clearance: float = Field(0.002, ge=0.0)  # m the open hand is raised clear of the table
    opposition_candidates: int = Field(9, ge=2)  # thumb opposition values tried when it misses
    sweep_step_m: float = Field(0.002, gt=0.0)
    sweep_step_rad: float = Field(0.02, gt=0.0)
    carry_to_reference: bool = True  # after the grasp, carry the object onto the reference (not its rest offset)
    carry_seconds: float = Field(0.4, gt=0.0)  # over which that correction blends in
    search_candidates: int = Field(64, ge=0)  # perturbed grasps replayed in the lift test (0: off)
    search_offset_m: float = Field(0.04, ge=0.0)  # wrist offset range along / across the fingers
    search_roll_deg: float = Field(30.0, ge=0.0)  # roll range about the palm normal
    search_hold_m: float = Field(0.02, gt=0.0)  # a grasp holds: object height within this of the reference


class ControlConfig(_Config):
    """The MuJoCo grasping environment (stage 7 trains in it, stage 8 evaluates in it)."""

    action_space: Literal["actuators6", "joints12"] = "actuators6"
    timestep: float = Field(0.004, gt=0.0, le=0.01)
    control_hz: float = Field(15.0, gt=0.0, le=200.0)
    hold_seconds: float = Field(0.5, ge=0.0)  # the last anchor held after the reference ends
    noslip_iterations: int = Field(10, ge=0)
    wrist_kp_pos: float = Field(800.0, gt=0.0)  # N/m
    wrist_kv_pos: float = Field(60.0, ge=0.0)  # N s/m
    wrist_kp_rot: float = Field(40.0, gt=0.0)  # N m/rad
    wrist_kv_rot: float = Field(2.0, ge=0.0)
    wrist_force: float = Field(80.0, gt=0.0)  # N, PD force limit
    wrist_torque: float = Field(8.0, gt=0.0)  # N m
    residual_wrist_pos: float = Field(0.02, gt=0.0)  # m per unit action
    residual_wrist_rot: float = Field(0.15, gt=0.0)  # rad per unit action
    residual_joints: float = Field(0.3, gt=0.0)  # rad per unit action
    x_range: Range = (-0.03, 0.03)  # m, the object's initial position offset
    y_range: Range = (-0.03, 0.03)
    yaw_range_deg: Range = (-20.0, 20.0)
    terminate_on_failure: bool = True
    anchor: AnchorConfig = AnchorConfig()
    reward: RewardConfig = RewardConfig()
    success: SuccessConfig = SuccessConfig()

    @model_validator(mode="after")
    def _ranges(self) -> ControlConfig:
        for name in ("x_range", "y_range", "yaw_range_deg"):
            _check_range(name, getattr(self, name))
        return self


class PolicyConfig(_Config):
    """Stage 7: PPO (stable-baselines3) on vectorized grasping environments."""

    mode: Literal["residual", "absolute"] = "residual"
    """``absolute`` is the paper's "No Residual": the policy outputs the targets, no anchor added.
    The per-object flow trains one policy per variant in ``evaluate.variants`` and sets this."""
    keep_best: bool = True  # keep the best checkpoint, not the last (gen2real.control.train)
    validation_trials: int = Field(16, ge=0)  # "best" on these deterministic trials (0: training success)
    validation_every: int = Field(10_240, ge=1)  # environment steps between validations
    best_window: int = Field(100, ge=1)  # episodes the training success rate is taken over (validation off)
    total_timesteps: int = Field(100_000, ge=1)
    n_envs: int = Field(2, ge=1, le=64)
    vec_env: Literal["subproc", "dummy"] = "subproc"
    n_steps: int = Field(512, ge=8)  # per environment per rollout
    batch_size: int = Field(256, ge=8)
    n_epochs: int = Field(10, ge=1)
    learning_rate: float = Field(1e-3, gt=0.0)
    learning_rate_final: float | None = Field(1e-4, gt=0.0)  # linear decay to this by the end (None: constant)
    gamma: float = Field(0.98, gt=0.0, le=1.0)
    gae_lambda: float = Field(0.95, gt=0.0, le=1.0)
    clip_range: float = Field(0.2, gt=0.0)
    ent_coef: float = Field(0.0, ge=0.0)
    target_kl: float | None = 0.05  # stop an update's epochs early past this KL (SB3 PPO)
    log_std_init: float = -2.0
    net_arch: tuple[int, ...] = (256, 256)


class EvaluateConfig(_Config):
    """Stage 8: randomized trials of each variant under the success criteria."""

    trials: int = Field(200, ge=1)
    n_envs: int = Field(2, ge=1, le=64)
    variants: tuple[Literal["residual", "replay", "absolute"], ...] = ("residual", "replay", "absolute")
    record_rollouts: int = Field(3, ge=0, le=20)
    seed_offset: int = 100_000  # evaluation trials never reuse a training seed


class Gen2RealConfig(_Config):
    """The whole configuration of one per-object run."""

    demo_source: Literal["ground_truth", "ground_truth_clean", "parsed"] = "parsed"
    """Where retargeting takes the human trajectory from: ``parsed`` (stages 3-4: the hand and
    object parsed from the video and aligned in the world), ``ground_truth`` (the GroundTruth hand
    as rendered, defects included; an evaluation mode) or ``ground_truth_clean`` (the
    demonstrator's plan, before defects)."""

    store: StoreConfig = StoreConfig()
    collision: CollisionConfig = CollisionConfig()
    scene: SceneConfig = SceneConfig()
    video: VideoConfig = VideoConfig()
    depth: DepthConfig = DepthConfig()
    parse: ParseConfig = ParseConfig()
    align: AlignConfig = AlignConfig()
    retarget: RetargetConfig = RetargetConfig()
    control: ControlConfig = ControlConfig()
    policy: PolicyConfig = PolicyConfig()
    evaluate: EvaluateConfig = EvaluateConfig()
