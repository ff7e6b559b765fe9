# Gen2Real base configuration. Every key is validated by gen2real/config/schema.py;
# profiles in configs/profiles/ overlay sizes and counts, `--set a.b=v` overrides a key.

# Where retargeting takes the human hand trajectory from: ground_truth (the synthetic
# demonstrator's GroundTruth hand as rendered: an evaluation mode, recorded in every
# downstream manifest), ground_truth_clean (its plan before defects), parsed (stages 3-5).
demo_source: ground_truth

store:
  # fsspec URL of the artifact store; null means <GEN2REAL_HOME>/store.
  root: null

collision:
  # Convex decomposition of the YCB mesh (coacd), cached as a CollisionAsset artifact.
  method: coacd
  target_faces: 1500        # quadric decimation before decomposition (open3d)
  threshold: 0.05           # coacd concavity threshold
  max_convex_hull: 16       # -1: no limit
  preprocess_mode: "off"    # coacd manifold preprocessing: on | off | auto
  resolution: 2000          # coacd sampling resolution
  mcts_iterations: 150
  seed: 0

scene:
  backend: mujoco
  timestep: 0.002           # s, physics step used to settle the object
  settle_seconds: 0.6       # s of free fall + settling after placement
  table:
    size: [0.8, 0.6]        # m, x and y extent of the table top (its top is world z = 0)
    friction: [1.0, 0.005, 0.0001]
    rgba: [0.42, 0.45, 0.5, 1.0]   # cool grey: unlike skin, as a hand segmenter wants
  object:
    rgba: [0.85, 0.85, 0.82, 1.0]
    density: 500.0          # kg/m^3 for objects without a catalogued mass
    friction: [1.0, 0.005, 0.0001]
  placement:
    # The object keeps its canonical YCB upright and gets a seeded random planar pose.
    x_range: [-0.06, 0.06]  # m
    y_range: [-0.06, 0.06]  # m
    yaw_range_deg: [-180.0, 180.0]
    drop_height: 0.002      # m above the table before settling
  camera:
    width: 320              # px
    height: 240             # px
    fovy_deg: 50.0          # vertical field of view
    distance: 0.45          # m from the look-at point
    elevation_deg: 45.0     # above the table plane
    azimuth_deg: 180.0      # 0 looks along +x (camera on -x side); 180: camera on +x side
    look_at: [0.0, 0.0, 0.05]
    znear: 0.05             # m
    zfar: 3.0               # m; depth beyond is invalid (0)
  render:
    shadows: false
    reflections: false
    skybox: false

video:
  backend: synthetic        # synthetic (offline demonstrator) | kling (image-to-video API)
  fps: 15.0
  duration: 4.0             # s
  phases: [0.35, 0.5, 0.7]  # ends of approach, pre-shape, close (fractions); then lift
  approach_distance: 0.12   # m the hand travels in along the approach direction
  lift_height: 0.10         # m
  hand_points: 778          # skin points of the hand model
  grasp:
    restarts: 16
    iterations: 300
    lr: 0.01
    max_part_points: 1200
    contact_tolerance: 0.005  # m: a fingertip this close to the surface is in contact
    max_penetration: 0.005    # m
  defects:                  # the defects of generated video; 0 switches one off
    hand_jitter_m: 0.004      # σ of per-frame wrist position noise
    hand_jitter_rad: 0.03     # σ of per-frame joint angle noise
    penetration_m: 0.006      # hand pushed into the object while holding it
    object_position_drift_m: 0.015   # total slow drift of the object over the clip
    object_scale_drift: 0.04  # apparent size grows by this fraction over the clip
    camera_drift_m: 0.01      # total camera translation drift
    camera_drift_deg: 1.0     # total camera rotation drift
    flicker: 0.04             # σ of per-frame brightness gain
  kling:
    api_base: https://api-singapore.klingai.com
    model_name: kling-v2-1
    mode: std
    duration: "5"
    poll_interval: 5.0        # s, first poll delay (then backoff)
    timeout: 900.0            # s deadline for a generation

depth:
  backend: mono-sim         # mono-sim (emulated network, offline) | network (local weights)
  weights_path: null        # network: a local Depth Anything folder (transformers format)
  mono_sim:                 # how a monocular video-depth network errs
    scale_range: [0.5, 2.0]   # one unknown scale per sequence
    shift_range: [-0.2, 0.2]  # and one unknown shift (m)
    blur_px: 1.5              # σ of the edge blur
    noise: 0.01               # relative noise
    flicker: 0.03             # σ of the per-frame scale flicker
  align:
    robust_loss: soft_l1      # scipy least_squares loss
    f_scale: 0.01             # m, inlier scale of the robust loss
    per_frame: true           # also refine each frame against the aligned first frame
    max_pixels: 20000         # pixels sampled per fit

retarget:
  method: optimize          # optimize | copy (the paper's "No Retargeting": joint map + wrist copied)
  robot: inspire_right      # configs/robots/<name>.yaml, or a path to such a file
  scale: 1.0                # human->robot hand scale about the wrist; auto = chain-length ratio
  orientation_weight: 0.05  # sqrt(λo), m per rad of wrist rotation error
  joint_weight: 0.005       # sqrt(λa), m per rad of joint-map disagreement
  smooth_weight: 0.02       # temporal smoothness (joints per rad, wrist position unitless)
  iterations: 25            # Levenberg-Marquardt iterations (all frames at once)
  restarts: 1               # restarts of frames left above tolerance
  tolerance: 0.002          # m mean fingertip error that counts as solved
  render_frames: 4          # frames of the retargeted hand rendered over the object
