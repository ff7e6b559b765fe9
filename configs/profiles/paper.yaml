# paper: the paper's settings (sizes and counts only), over the schema's defaults.
collision:
  target_faces: 4000
  threshold: 0.04
  max_convex_hull: 32
scene:
  camera:
    width: 640
    height: 480
video:
  fps: 24.0
  duration: 5.0
  grasp:
    restarts: 32
    iterations: 500
policy:
  total_timesteps: 1000000
evaluate:
  trials: 1000
piom:
  data:
    pretrain_seeds: 24
    finetune_seeds: 4
    test_seeds: 3
  train:
    pretrain_epochs: 100
    finetune_epochs: 50
