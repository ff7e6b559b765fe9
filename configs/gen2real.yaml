# Gen2Real base configuration. Every key is validated by gen2real/config/schema.py;
# profiles in configs/profiles/ overlay sizes and counts, `--set a.b=v` overrides a key.

# Where retargeting takes the human hand trajectory from: ground_truth (the synthetic
# demonstrator's GroundTruth hand as rendered: an evaluation mode, recorded in every
# downstream manifest), ground_truth_clean (its plan before defects), parsed (stages 3-5).
demo_source: parsed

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
    # object: aim at the placed object and back off from `distance` until the object and
    # `headroom_m` above it (the hand over a top grasp) fit the image with `margin` to spare
    # on each side, as one frames a photo (a tall bottle on the fixed camera was cut by the
    # top edge, and so was the hand grasping it); fixed: look_at and distance as given.
    framing: object
    headroom_m: 0.12        # m above the object's top kept in view
    margin: 0.08            # fraction of the width / height left free on each side
    max_distance: 1.5       # m
  render:
    shadows: false
    reflections: false
    skybox: false
  # Static background shapes on the far side of the table, drawn only (no collision): the 3-D
  # structure a real scene has. Camera-motion estimation (stage 4) registers the background,
  # and a bare table top is a plane along which registration slides. []: none.
  props:
    - {shape: box, xy: [-0.30, 0.20], size: [0.05, 0.04, 0.07], yaw_deg: 20.0, rgba: [0.25, 0.35, 0.6, 1.0]}
    - {shape: cylinder, xy: [-0.32, -0.18], size: [0.04, 0.0, 0.09], yaw_deg: 0.0, rgba: [0.3, 0.5, 0.35, 1.0]}
    - {shape: box, xy: [-0.15, 0.26], size: [0.06, 0.03, 0.03], yaw_deg: -35.0, rgba: [0.45, 0.4, 0.55, 1.0]}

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
  shape_weight: 0.5         # sqrt(λk): the robot config's finger-shape keypoints, relative to the tips
  smooth_weight: 0.02       # temporal smoothness (joints per rad, wrist position unitless)
  iterations: 25            # Levenberg-Marquardt iterations (all frames at once)
  restarts: 1               # restarts of frames left above tolerance
  tolerance: 0.002          # m mean fingertip error that counts as solved
  render_frames: 4          # frames of the retargeted hand rendered over the object

control:                    # the MuJoCo grasping environment (stages 7 and 8)
  action_space: actuators6  # actuators6 (the real hand: 6 actuators + couplings) | joints12 (the paper's sim)
  timestep: 0.004           # s, physics step (0.002 gives the same replay outcomes at half the speed)
  control_hz: 15.0          # policy rate; the anchor is resampled to it
  hold_seconds: 0.5         # the last anchor frame held after the demonstration ends
  noslip_iterations: 10      # MuJoCo noslip solver passes: held objects do not creep out of the grip
  wrist_kp_pos: 800.0       # wrist PD (position actuators on the floating wrist), N/m
  wrist_kv_pos: 60.0
  wrist_kp_rot: 40.0        # N m / rad
  wrist_kv_rot: 2.0
  wrist_force: 80.0         # N, PD force limit
  wrist_torque: 8.0         # N m
  residual_wrist_pos: 0.02  # m per unit of residual action
  residual_wrist_rot: 0.15  # rad per unit
  residual_joints: 0.3      # rad per unit
  x_range: [-0.03, 0.03]    # m, random initial object offset (the anchor moves with it)
  y_range: [-0.03, 0.03]
  yaw_range_deg: [-20.0, 20.0]
  terminate_on_failure: true  # training episodes end at the first step failing a criterion
  anchor:                   # grasp closure of the anchor (gen2real/control/anchor.py)
    closure: true           # false: the retargeted trajectory itself (the paper's anchor)
    lift_threshold: 0.005   # m the object reference rises to count as lifted
    grasp_lead_seconds: 0.1 # the grasp frame, this long before the lift
    close_seconds: 0.8      # approach (first half) then closing (second half) before it
    palm_margin: 0.004      # m left between palm and object after the approach
    approach_max: 0.05      # m, the furthest the wrist moves toward the object
    squeeze: 0.25           # rad past first contact: the grip
    contact_tolerance: 0.001  # m, a link this close touches
    table_clearance: 0.002  # m the open hand is raised clear of the table before approaching
    opposition_candidates: 9  # thumb opposition values tried when the thumb misses the object
    sweep_step_m: 0.002
    sweep_step_rad: 0.02
    carry_to_reference: true  # after the grasp the wrist carries the object onto the reference
    carry_seconds: 0.4      # over which that correction of the rest-vs-reference offset blends in
    search_candidates: 64   # lift test: perturbed grasps replayed, the best-holding one kept (0: off)
    search_offset_m: 0.04   # wrist offset range along and across the fingers
    search_roll_deg: 30.0   # roll range about the palm normal
    search_hold_m: 0.02     # a grasp holds when the object's height stays this close to the reference's
  reward:                   # r = λo r_O + λw r_w + λq r_q + λc r_C; each tracking term exp(-Σ k·error)
    object_weight: 1.0
    wrist_weight: 0.3
    finger_weight: 0.3
    contact_weight: 0.3
    object_pos_scale: 40.0  # per m
    object_rot_scale: 2.0   # per rad
    object_vel_scale: 2.0   # per m/s
    wrist_pos_scale: 30.0
    wrist_rot_scale: 2.0
    wrist_vel_scale: 1.0
    joint_scale: 3.0        # per rad of mean joint error
    joint_vel_scale: 0.1
    contact_force_threshold: 0.2  # N for a fingertip to count as touching
  success:                  # the paper's criteria, checked at every control step
    rotation_deg: 30.0
    translation_m: 0.03
    joint_position_m: 0.08
    fingertip_position_m: 0.06

policy:                     # stage 7: stable-baselines3 PPO
  mode: residual            # set per variant by the flow (residual | absolute = "No Residual")
  keep_best: true           # keep the best checkpoint (not the last): best on the validation trials
  validation_trials: 16     # deterministic randomized trials (own seed) before, during and after training
  validation_every: 10240   # environment steps between validations
  best_window: 100          # validation_trials 0: best = training success over this many episodes
  total_timesteps: 100000
  n_envs: 2                 # worker processes (subproc) or in-process envs (dummy)
  vec_env: subproc
  n_steps: 512              # per env per rollout
  batch_size: 256
  n_epochs: 10
  learning_rate: 0.001
  learning_rate_final: 0.0001  # linear decay to this by the end of the run (null: constant)
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  target_kl: 0.05           # stop an update's epochs early past this KL (null: never)
  log_std_init: -2.0        # initial exploration noise exp(-2) = 0.14 of a unit action
  net_arch: [256, 256]

evaluate:                   # stage 8
  trials: 200               # randomized trials per variant (the paper profile: 1000)
  n_envs: 2                 # worker processes
  variants: [residual, replay, absolute]   # residual PPO, anchor replay, No Residual
  record_rollouts: 3        # per variant, into rollouts.mcap
  seed_offset: 100000       # evaluation trial seeds never overlap training seeds
