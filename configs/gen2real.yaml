# Gen2Real base configuration. Every key is validated by gen2real/config/schema.py;
# profiles in configs/profiles/ overlay sizes and counts, `--set a.b=v` overrides a key.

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
    rgba: [0.55, 0.42, 0.3, 1.0]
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
