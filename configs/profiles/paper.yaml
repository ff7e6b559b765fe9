# paper: the paper's settings (sizes and counts only).
collision:
  target_faces: 4000
  threshold: 0.04
  max_convex_hull: 32
scene:
  camera:
    width: 640
    height: 480
