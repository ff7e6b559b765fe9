# Inspire RH56 right hand (the project's MJCF). Any hand given as a URDF/MJCF plus such a
# file goes through the same code (gen2real/robot/config.py).
name: inspire_right
model: package://gen2real/robot/assets/inspire_right.xml   # or a path relative to this file
wrist_body: wrist
joints: [thumb_proximal_yaw_joint, thumb_proximal_pitch_joint, thumb_intermediate_joint, thumb_distal_joint,
         index_proximal_joint, index_intermediate_joint, middle_proximal_joint, middle_intermediate_joint,
         ring_proximal_joint, ring_intermediate_joint, pinky_proximal_joint, pinky_intermediate_joint]
actuators:    # actuator name -> the joint it drives (in this order: the actuated-joint vector)
  thumb_yaw: thumb_proximal_yaw_joint
  thumb_pitch: thumb_proximal_pitch_joint
  index: index_proximal_joint
  middle: middle_proximal_joint
  ring: ring_proximal_joint
  pinky: pinky_proximal_joint
keypoints:    # finger-shape keypoints: robot link frame (its joint) -> human joint keypoint
  thumb_intermediate: thumb_mcp
  thumb_distal: thumb_ip
  index_proximal: index_mcp
  index_intermediate: index_pip
  middle_proximal: middle_mcp
  middle_intermediate: middle_pip
  ring_proximal: ring_mcp
  ring_intermediate: ring_pip
  pinky_proximal: little_mcp
  pinky_intermediate: little_pip
closing_actuators: [thumb_pitch, index, middle, ring, pinky]   # rising values close the hand
opposition_actuator: thumb_yaw   # turns the thumb toward the fingers
couplings:    # follower = multiplier * source + offset
  - {follower: thumb_intermediate_joint, source: thumb_proximal_pitch_joint, multiplier: 1.334, offset: 0.0}
  - {follower: thumb_distal_joint, source: thumb_proximal_pitch_joint, multiplier: 0.667, offset: 0.0}
  - {follower: index_intermediate_joint, source: index_proximal_joint, multiplier: 1.06399, offset: -0.04545}
  - {follower: middle_intermediate_joint, source: middle_proximal_joint, multiplier: 1.06399, offset: -0.04545}
  - {follower: ring_intermediate_joint, source: ring_proximal_joint, multiplier: 1.06399, offset: -0.04545}
  - {follower: pinky_intermediate_joint, source: pinky_proximal_joint, multiplier: 1.06399, offset: -0.04545}
fingertips:   # robot fingertip site -> human keypoint (MANO order names)
  thumb_tip: thumb_tip
  index_tip: index_tip
  middle_tip: middle_tip
  ring_tip: ring_tip
  pinky_tip: little_tip
# The human wrist frame (x along the middle finger, y toward the thumb, z out of the back of
# the hand) expressed in the robot's wrist frame, as columns: R_robot = R_human @ human_axes^T.
human_wrist_axes_in_robot: [[0, 0, -1], [0, 1, 0], [1, 0, 0]]
# Human joint angles -> robot actuated joints (the joint-similarity targets, and the whole of
# the "No Retargeting" variant): robot joint = scale * sum of the human joints' anatomical
# component (flexion / abduction / twist, gen2real/hand/limits.py) + offset. Components as the
# anatomy pairs them (thumb opposition = the thumb's MCP+IP flexion in this hand model's thumb
# frame; pitch = CMC abduction; a finger = its MCP+PIP+DIP flexion, since the Inspire couples
# its two joints); scale and offset fitted by least squares to the optimizer's solutions
# (joint weight 0) on the six paper objects' clean GroundTruth (python scripts/fit_joint_map.py),
# the index-to-little fingers sharing the middle finger's fit (the best conditioned; the four
# are kinematically identical on the Inspire).
joint_map:
  - {robot: thumb_proximal_yaw_joint, human: [thumb_mcp, thumb_ip], component: flexion, scale: 0.99, offset: 0.22}
  - {robot: thumb_proximal_pitch_joint, human: [thumb_cmc], component: abduction, scale: -0.96, offset: 0.0}
  - {robot: index_proximal_joint, human: [index_mcp, index_pip, index_dip], component: flexion, scale: 0.19, offset: 0.22}
  - {robot: middle_proximal_joint, human: [middle_mcp, middle_pip, middle_dip], component: flexion, scale: 0.19, offset: 0.22}
  - {robot: ring_proximal_joint, human: [ring_mcp, ring_pip, ring_dip], component: flexion, scale: 0.19, offset: 0.22}
  - {robot: pinky_proximal_joint, human: [little_mcp, little_pip, little_dip], component: flexion, scale: 0.19, offset: 0.22}
# The real RH56's register block (rollout on hardware, gen2real/rollout/inspire.py): its degrees
# of freedom in register order (little, ring, middle, index, thumb bend, thumb rotation), each the
# simulated actuator it is and the map between that joint's angle and the register's 0-1000
# (1000 = open, 0 = closed). The angles are the MJCF's actuator ranges; calibrate them on the
# real hand by commanding 0 and 1000 and reading the joint angles off (tools: a protractor or
# the hand-eye camera).
hardware:
  protocol: inspire-rh56
  # FORCE_ACT's scale at the fingertip, N per unit: index 0.0075, middle 0.0065, thumb bend 0.0125, as
  # measured against a force meter on an RH56DFX (correlllab/rh56_controller, 2025-11-04: 7.06 /
  # 6.47 / 12.93 N at 1000). Ring and little are taken as the middle-index mean, thumb rotation as the
  # thumb bend (not measured there).
  newton_per_force_unit: 0.007
  dofs:
    - {actuator: pinky, q_open: 0.0, q_closed: 1.47}
    - {actuator: ring, q_open: 0.0, q_closed: 1.47}
    - {actuator: middle, q_open: 0.0, q_closed: 1.47, newton_per_force_unit: 0.0065}
    - {actuator: index, q_open: 0.0, q_closed: 1.47, newton_per_force_unit: 0.0075}
    - {actuator: thumb_pitch, q_open: 0.0, q_closed: 0.6, newton_per_force_unit: 0.0125}
    - {actuator: thumb_yaw, q_open: 0.0, q_closed: 1.308, newton_per_force_unit: 0.0125}
