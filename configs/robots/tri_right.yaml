# Tri: a small three-finger right hand (thumb, index, middle; 9 joints, 4 actuators) written by
# the project (gen2real/robot/assets/tri_right.xml) so that every stage is tested with a second
# hand of another joint count than the Inspire's.
name: tri_right
model: package://gen2real/robot/assets/tri_right.xml   # or a path relative to this file
wrist_body: wrist
joints: [thumb_yaw_joint, thumb_proximal_joint, thumb_distal_joint,
         index_proximal_joint, index_intermediate_joint, index_distal_joint,
         middle_proximal_joint, middle_intermediate_joint, middle_distal_joint]
actuators:    # actuator name -> the joint it drives (in this order: the actuated-joint vector)
  thumb_yaw: thumb_yaw_joint
  thumb_flex: thumb_proximal_joint
  index: index_proximal_joint
  middle: middle_proximal_joint
keypoints:    # finger-shape keypoints: robot link frame (its joint) -> human joint keypoint
  thumb_proximal: thumb_mcp
  thumb_distal: thumb_ip
  index_proximal: index_mcp
  index_intermediate: index_pip
  index_distal: index_dip
  middle_proximal: middle_mcp
  middle_intermediate: middle_pip
  middle_distal: middle_dip
closing_actuators: [thumb_flex, index, middle]   # rising values close the hand
opposition_actuator: thumb_yaw   # swings the thumb under the palm, toward the fingers
couplings:    # follower = multiplier * source + offset
  - {follower: thumb_distal_joint, source: thumb_proximal_joint, multiplier: 1.0, offset: 0.0}
  - {follower: index_intermediate_joint, source: index_proximal_joint, multiplier: 1.0, offset: 0.0}
  - {follower: index_distal_joint, source: index_proximal_joint, multiplier: 0.7, offset: 0.0}
  - {follower: middle_intermediate_joint, source: middle_proximal_joint, multiplier: 1.0, offset: 0.0}
  - {follower: middle_distal_joint, source: middle_proximal_joint, multiplier: 0.7, offset: 0.0}
fingertips:   # robot fingertip site -> human keypoint (MANO order names)
  thumb_tip: thumb_tip
  index_tip: index_tip
  middle_tip: middle_tip
# The wrist frame of this model is the human convention (x along the middle finger, y toward
# the thumb, z out of the back of the hand): the identity.
human_wrist_axes_in_robot: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
# Human joint angles -> robot actuated joints (see inspire_right.yaml): robot joint = scale *
# sum of the human joints' anatomical component + offset. Set by hand, not fitted (a finger's
# three joints turn 2.7x its proximal one, hence 0.37); scripts/fit_joint_map.py --robot
# tri_right fits them to the optimizer's solutions once a store holds GroundTruth hands.
joint_map:
  - {robot: thumb_yaw_joint, human: [thumb_cmc], component: abduction, scale: 1.0, offset: 0.3}
  - {robot: thumb_proximal_joint, human: [thumb_mcp, thumb_ip], component: flexion, scale: 0.5, offset: 0.1}
  - {robot: index_proximal_joint, human: [index_mcp, index_pip, index_dip], component: flexion, scale: 0.37, offset: 0.0}
  - {robot: middle_proximal_joint, human: [middle_mcp, middle_pip, middle_dip], component: flexion, scale: 0.37, offset: 0.0}
