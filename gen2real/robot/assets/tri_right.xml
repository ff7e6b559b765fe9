<!--
  Tri: a small three-finger right hand (thumb, index, middle) written by the Gen2Real project
  for MuJoCo, so that every stage is exercised with a hand other than the Inspire RH56: 9 joints
  driven by 4 actuators through 5 linear couplings (the Inspire: 12 joints, 6 actuators).

  Frames (metres, radians): the wrist body's frame is the human wrist convention itself (x along
  the middle finger, y toward the thumb, z out of the back of the hand), so the robot config's
  human_wrist_axes_in_robot is the identity. Sizes follow the project's human hand model at rest
  (gen2real/hand): finger bases 0.088-0.092 m from the wrist, fingertips 0.18-0.19 m; the thumb's
  CMC, MCP and IP joints sit where the human's do.
  Joints: thumb_yaw_joint (opposition, at the CMC, about -x: the thumb swings under the palm),
  thumb_proximal_joint (flexion at the MCP), thumb_distal_joint (IP, = 1.0 x proximal);
  {index,middle}_proximal_joint (MCP flexion about +y: the finger curls toward -z, the palm
  side), {index,middle}_intermediate_joint (= 1.0 x proximal), {index,middle}_distal_joint
  (= 0.7 x proximal).
  Collision: primitives only (a box palm, capsule phalanges). Masses from the geoms (about
  0.34 kg in all). Wrist: the floating 6-D joint set (3 slides, 3 hinges) the grasping
  environment drives with its PD, as in inspire_right.xml.
-->
<mujoco model="tri_right">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="tri">
      <joint damping="0.05" armature="0.001" frictionloss="0.002"/>
      <position kp="5.0" forcerange="-2 2"/>
      <geom type="capsule" size="0.008" mass="0.012" rgba="0.55 0.6 0.7 1" friction="1.0 0.01 0.001" condim="4"
            solref="0.004 1" solimp="0.95 0.99 0.001"/>
      <site type="sphere" size="0.004" rgba="1 0.2 0.2 1" group="4"/>
      <default class="tri_wrist">
        <joint damping="0" armature="0.01" frictionloss="0" limited="false"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="wrist" childclass="tri">
      <joint name="wrist_x" class="tri_wrist" type="slide" axis="1 0 0"/>
      <joint name="wrist_y" class="tri_wrist" type="slide" axis="0 1 0"/>
      <joint name="wrist_z" class="tri_wrist" type="slide" axis="0 0 1"/>
      <joint name="wrist_rx" class="tri_wrist" type="hinge" axis="1 0 0"/>
      <joint name="wrist_ry" class="tri_wrist" type="hinge" axis="0 1 0"/>
      <joint name="wrist_rz" class="tri_wrist" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="0.01" diaginertia="1e-5 1e-5 1e-5"/>
      <site name="wrist_site" pos="0 0 0" size="0.006"/>
      <body name="palm">
        <geom name="palm" type="box" pos="0.046 0.006 0" size="0.044 0.026 0.011" mass="0.25"/>
        <site name="palm_site" pos="0.05 0.006 -0.011"/>

        <body name="thumb_base" pos="0.025 0.02 -0.012">
          <joint name="thumb_yaw_joint" axis="-1 0 0" range="0 1.2"/>
          <geom name="thumb_base" size="0.009" fromto="0 0 0 0.0286 0.0332 -0.0138"/>
          <body name="thumb_proximal" pos="0.0286 0.0332 -0.0138">
            <joint name="thumb_proximal_joint" axis="-0.7801 0.5418 -0.3128" range="0 1.0"/>
            <geom name="thumb_proximal" size="0.0085" fromto="0 0 0 0.0199 0.0232 -0.0097" mass="0.01"/>
            <body name="thumb_distal" pos="0.0199 0.0232 -0.0097">
              <joint name="thumb_distal_joint" axis="-0.7801 0.5418 -0.3128" range="0 1.1"/>
              <geom name="thumb_distal" size="0.008" fromto="0 0 0 0.015 0.0173 -0.0072" mass="0.008"/>
              <site name="thumb_tip" pos="0.0187 0.0216 -0.009"/>
            </body>
          </body>
        </body>

        <body name="index_proximal" pos="0.088 0.022 0">
          <joint name="index_proximal_joint" axis="0 1 0" range="0 1.4"/>
          <geom name="index_proximal" fromto="0 0 0 0.040 0 0"/>
          <body name="index_intermediate" pos="0.040 0 0">
            <joint name="index_intermediate_joint" axis="0 1 0" range="0 1.5"/>
            <geom name="index_intermediate" size="0.0075" fromto="0 0 0 0.024 0 0" mass="0.008"/>
            <body name="index_distal" pos="0.024 0 0">
              <joint name="index_distal_joint" axis="0 1 0" range="0 1.0"/>
              <geom name="index_distal" size="0.007" fromto="0 0 0 0.016 0 0" mass="0.006"/>
              <site name="index_tip" pos="0.022 0 0"/>
            </body>
          </body>
        </body>

        <body name="middle_proximal" pos="0.092 -0.008 0">
          <joint name="middle_proximal_joint" axis="0 1 0" range="0 1.4"/>
          <geom name="middle_proximal" fromto="0 0 0 0.044 0 0"/>
          <body name="middle_intermediate" pos="0.044 0 0">
            <joint name="middle_intermediate_joint" axis="0 1 0" range="0 1.5"/>
            <geom name="middle_intermediate" size="0.0075" fromto="0 0 0 0.027 0 0" mass="0.008"/>
            <body name="middle_distal" pos="0.027 0 0">
              <joint name="middle_distal_joint" axis="0 1 0" range="0 1.0"/>
              <geom name="middle_distal" size="0.007" fromto="0 0 0 0.017 0 0" mass="0.006"/>
              <site name="middle_tip" pos="0.023 0 0"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- neighbouring links touch by construction -->
    <exclude body1="palm" body2="thumb_base"/>
    <exclude body1="palm" body2="thumb_proximal"/>
    <exclude body1="thumb_base" body2="thumb_proximal"/>
    <exclude body1="thumb_proximal" body2="thumb_distal"/>
    <exclude body1="palm" body2="index_proximal"/>
    <exclude body1="palm" body2="middle_proximal"/>
    <exclude body1="index_proximal" body2="index_intermediate"/>
    <exclude body1="index_intermediate" body2="index_distal"/>
    <exclude body1="middle_proximal" body2="middle_intermediate"/>
    <exclude body1="middle_intermediate" body2="middle_distal"/>
  </contact>

  <equality>
    <joint joint1="thumb_distal_joint" joint2="thumb_proximal_joint" polycoef="0 1.0 0 0 0" solref="0.005 1" solimp="0.95 0.99 0.001"/>
    <joint joint1="index_intermediate_joint" joint2="index_proximal_joint" polycoef="0 1.0 0 0 0" solref="0.005 1" solimp="0.95 0.99 0.001"/>
    <joint joint1="index_distal_joint" joint2="index_proximal_joint" polycoef="0 0.7 0 0 0" solref="0.005 1" solimp="0.95 0.99 0.001"/>
    <joint joint1="middle_intermediate_joint" joint2="middle_proximal_joint" polycoef="0 1.0 0 0 0" solref="0.005 1" solimp="0.95 0.99 0.001"/>
    <joint joint1="middle_distal_joint" joint2="middle_proximal_joint" polycoef="0 0.7 0 0 0" solref="0.005 1" solimp="0.95 0.99 0.001"/>
  </equality>

  <actuator>
    <position name="thumb_yaw" class="tri" joint="thumb_yaw_joint" ctrlrange="0 1.2"/>
    <position name="thumb_flex" class="tri" joint="thumb_proximal_joint" ctrlrange="0 1.0"/>
    <position name="index" class="tri" joint="index_proximal_joint" ctrlrange="0 1.4"/>
    <position name="middle" class="tri" joint="middle_proximal_joint" ctrlrange="0 1.4"/>
  </actuator>
</mujoco>
