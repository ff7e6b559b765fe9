# quick: seconds to a few minutes; tests and CI. Sizes and counts only, over the schema's defaults.
collision:
  target_faces: 600
  threshold: 0.1
  max_convex_hull: 8
  resolution: 1000
  mcts_iterations: 60
scene:
  settle_seconds: 0.3
video:
  fps: 8.0
  duration: 3.0
  hand_points: 400
  grasp:
    restarts: 8
    iterations: 150
    max_part_points: 600
retarget:
  iterations: 20
  render_frames: 2
policy:
  total_timesteps: 16384
  learning_rate: 0.001  # a 16k-step run needs the larger steps (its tests' margins were measured with them)
  learning_rate_final: 0.0001
  n_envs: 1
  n_steps: 256
  batch_size: 128
evaluate:
  trials: 4
  n_envs: 1
  record_rollouts: 1
  strength_trials: 1  # the none and strong strengths: one trial each per variant
parse:
  hand:
    init_candidates: 12
    refine_iterations: 120
    track_iterations: 40
align:
  camera:
    refine_points: 2000
piom:  # the model's architecture is the shipped checkpoint's in every profile: only data and epochs shrink
  data:
    max_train_objects: 3
    max_test_objects: 2
    max_strategies: 1
    pretrain_seeds: 2
    finetune_seeds: 0
    test_seeds: 1
    workers: 1
  train:
    pretrain_epochs: 2
    finetune_epochs: 1
rollout:
  trials: 2
  record_rollouts: 1
control:
  anchor:
    search_trials: 0  # the grasp search's robustness trials cost ~20 s a task; tests/control/test_anchor.py turns them on
