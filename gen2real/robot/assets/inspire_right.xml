<!--
  Inspire RH56 right hand, written by the Gen2Real project for MuJoCo.

  Kinematics: joint origins, axes, ranges and couplings are the published figures (see
  ../shared/ASSETS.md; read off the dex-urdf model). URDF rpy is fixed-axis roll-pitch-yaw,
  which is MuJoCo's extrinsic (upper-case) "XYZ" Euler sequence. Frames: the wrist body is the URDF's
  `base`; `hand_base_link` is the palm.
  12 joints, 6 actuated (thumb yaw, thumb pitch, four finger proximals); the other six follow
  through joint equalities (thumb intermediate = 1.334 pitch, thumb distal = 0.667 pitch,
  finger intermediate = 1.06399 proximal - 0.04545).
  Collision: primitives only (a box palm, capsule phalanges) for fast contacts.
  Masses: the real hand weighs about 0.54 kg with its linear actuators in the palm, so the
  palm carries 0.42 kg and each phalanx 10-18 g (the URDF's link masses are shells only).
  Wrist: a floating 6-D joint set (3 slides, 3 hinges) for simulation, undamped here; the
  environment adds its PD control.
-->
<mujoco model="inspire_rh56_right">
  <compiler angle="radian" eulerseq="XYZ" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="inspire">
      <joint damping="0.05" armature="0.001" frictionloss="0.002"/>
      <position kp="5.0" forcerange="-2 2"/>
      <geom type="capsule" rgba="0.75 0.75 0.78 1" friction="1.0 0.01 0.001" condim="4"
            solref="0.004 1" solimp="0.95 0.99 0.001"/>
      <site type="sphere" size="0.004" rgba="1 0.2 0.2 1" group="4"/>
      <default class="wrist">
        <joint damping="0" armature="0.01" frictionloss="0" limited="false"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="wrist" childclass="inspire">
      <joint name="wrist_x" class="wrist" type="slide" axis="1 0 0"/>
      <joint name="wrist_y" class="wrist" type="slide" axis="0 1 0"/>
      <joint name="wrist_z" class="wrist" type="slide" axis="0 0 1"/>
      <joint name="wrist_rx" class="wrist" type="hinge" axis="1 0 0"/>
      <joint name="wrist_ry" class="wrist" type="hinge" axis="0 1 0"/>
      <joint name="wrist_rz" class="wrist" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="0.01" diaginertia="1e-5 1e-5 1e-5"/>
      <site name="wrist_site" pos="0 0 0" size="0.006"/>
      <body name="hand_base_link" euler="-1.57079 0 3.14159">
        <inertial pos="-0.0025 -0.066 0.002" mass="0.42" diaginertia="3.6e-4 2.5e-4 2.3e-4"/>
        <geom name="palm" type="box" pos="0 -0.072 -0.003" size="0.013 0.062 0.042"/>
        <site name="palm_site" pos="-0.013 -0.09 -0.003"/>

        <body name="thumb_proximal_base" pos="-0.01696 -0.0691 -0.02045" euler="1.5708 -1.5708 0">
          <inertial pos="-0.0048 0.0009 -0.0076" mass="0.006" diaginertia="4e-7 4e-7 4e-7"/>
          <joint name="thumb_proximal_yaw_joint" axis="0 0 -1" range="0 1.308"/>
          <geom name="thumb_base" size="0.009" fromto="0 0 -0.004 -0.0088 0.0109 -0.0093"/>
          <body name="thumb_proximal" pos="-0.0088099 0.010892 -0.00925" euler="1.5708 0 2.8587">
            <inertial pos="0.022 0.0128 -0.008" mass="0.018" diaginertia="3e-6 3e-6 1.5e-6"/>
            <joint name="thumb_proximal_pitch_joint" axis="0 0 1" range="0 0.6"/>
            <geom name="thumb_proximal" size="0.0095" fromto="0 0 -0.006 0.04407 0.034553 -0.006"/>
            <body name="thumb_intermediate" pos="0.04407 0.034553 -0.0008">
              <inertial pos="0.0096 -0.0016 -0.0072" mass="0.012" diaginertia="6e-7 6e-7 4e-7"/>
              <joint name="thumb_intermediate_joint" axis="0 0 1" range="0 0.8"/>
              <geom name="thumb_intermediate" size="0.0085" fromto="0 0 -0.006 0.020248 0.010156 -0.006"/>
              <body name="thumb_distal" pos="0.020248 0.010156 -0.0012">
                <inertial pos="0.0093 0.005 -0.006" mass="0.010" diaginertia="4e-7 4e-7 3e-7"/>
                <joint name="thumb_distal_joint" axis="0 0 1" range="0 0.4"/>
                <geom name="thumb_distal" size="0.008" fromto="0 0 -0.006 0.0162 0.0112 -0.006"/>
                <site name="thumb_tip" pos="0.0202 0.0140 -0.006"/>
              </body>
            </body>
          </body>
        </body>

        <body name="index_proximal" pos="0.00028533 -0.13653 -0.032268" euler="-3.1067 0 0">
          <inertial pos="0.0012 0.0119 -0.006" mass="0.015" diaginertia="1.5e-6 6e-7 1.5e-6"/>
          <joint name="index_proximal_joint" axis="0 0 1" range="0 1.47"/>
          <geom name="index_proximal" size="0.0085" fromto="0 0 -0.006 -0.0026138 0.032026 -0.006"/>
          <body name="index_intermediate" pos="-0.0026138 0.032026 -0.001">
            <inertial pos="0.002 0.0196 -0.005" mass="0.012" diaginertia="1.5e-6 5e-7 1.5e-6"/>
            <joint name="index_intermediate_joint" axis="0 0 1" range="-0.04545 1.56"/>
            <geom name="index_intermediate" size="0.0075" fromto="0 0 -0.005 -0.0008 0.0405 -0.005"/>
            <site name="index_tip" pos="-0.0008 0.045 -0.005"/>
          </body>
        </body>

        <body name="middle_proximal" pos="0.00028533 -0.1371 -0.01295" euler="-3.1416 0 0">
          <inertial pos="0.0013 0.0119 -0.006" mass="0.015" diaginertia="1.5e-6 6e-7 1.5e-6"/>
          <joint name="middle_proximal_joint" axis="0 0 1" range="0 1.47"/>
          <geom name="middle_proximal" size="0.0085" fromto="0 0 -0.006 -0.0024229 0.032041 -0.006"/>
          <body name="middle_intermediate" pos="-0.0024229 0.032041 -0.001">
            <inertial pos="0.0019 0.0208 -0.005" mass="0.013" diaginertia="1.7e-6 5e-7 1.7e-6"/>
            <joint name="middle_intermediate_joint" axis="0 0 1" range="-0.04545 1.56"/>
            <geom name="middle_intermediate" size="0.0075" fromto="0 0 -0.005 -0.001 0.0435 -0.005"/>
            <site name="middle_tip" pos="-0.001 0.048 -0.005"/>
          </body>
        </body>

        <body name="ring_proximal" pos="0.00028533 -0.13691 0.0062872" euler="3.0892 0 0">
          <inertial pos="0.0013 0.0119 -0.006" mass="0.015" diaginertia="1.5e-6 6e-7 1.5e-6"/>
          <joint name="ring_proximal_joint" axis="0 0 1" range="0 1.47"/>
          <geom name="ring_proximal" size="0.0085" fromto="0 0 -0.006 -0.0024229 0.032041 -0.006"/>
          <body name="ring_intermediate" pos="-0.0024229 0.032041 -0.001">
            <inertial pos="0.0022 0.0196 -0.005" mass="0.012" diaginertia="1.5e-6 5e-7 1.5e-6"/>
            <joint name="ring_intermediate_joint" axis="0 0 1" range="-0.04545 1.56"/>
            <geom name="ring_intermediate" size="0.0075" fromto="0 0 -0.005 -0.0008 0.0405 -0.005"/>
            <site name="ring_tip" pos="-0.0008 0.045 -0.005"/>
          </body>
        </body>

        <body name="pinky_proximal" pos="0.00028533 -0.13571 0.025488" euler="3.0369 0 0">
          <inertial pos="0.0013 0.0119 -0.006" mass="0.014" diaginertia="1.3e-6 5e-7 1.3e-6"/>
          <joint name="pinky_proximal_joint" axis="0 0 1" range="0 1.47"/>
          <geom name="pinky_proximal" size="0.008" fromto="0 0 -0.006 -0.0024229 0.032041 -0.006"/>
          <body name="pinky_intermediate" pos="-0.0024229 0.032041 -0.001">
            <inertial pos="0.002 0.016 -0.005" mass="0.010" diaginertia="1e-6 4e-7 1e-6"/>
            <joint name="pinky_intermediate_joint" axis="0 0 1" range="-0.04545 1.56"/>
            <geom name="pinky_intermediate" size="0.007" fromto="0 0 -0.005 -0.0008 0.0325 -0.005"/>
            <site name="pinky_tip" pos="-0.0008 0.037 -0.005"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- neighbouring links touch by construction -->
    <exclude body1="hand_base_link" body2="thumb_proximal_base"/>
    <exclude body1="hand_base_link" body2="thumb_proximal"/>
    <exclude body1="thumb_proximal_base" body2="thumb_proximal"/>
    <exclude body1="thumb_proximal" body2="thumb_intermediate"/>
    <exclude body1="thumb_intermediate" body2="thumb_distal"/>
    <exclude body1="hand_base_link" body2="index_proximal"/>
    <exclude body1="hand_base_link" body2="middle_proximal"/>
    <exclude body1="hand_base_link" body2="ring_proximal"/>
    <exclude body1="hand_base_link" body2="pinky_proximal"/>
    <exclude body1="index_proximal" body2="index_intermediate"/>
    <exclude body1="middle_proximal" body2="middle_intermediate"/>
    <exclude body1="ring_proximal" body2="ring_intermediate"/>
    <exclude body1="pinky_proximal" body2="pinky_intermediate"/>
  </contact>

  <equality>
    <joint joint1="thumb_intermediate_joint" joint2="thumb_proximal_pitch_joint" polycoef="0 1.334 0 0 0" solref="0.005 1" solimp="0.95 0.99 0.001"/>
    <joint joint1="thumb_distal_joint" joint2="thumb_proximal_pitch_joint" polycoef="0 0.667 0 0 0" solref="0.005 1" solimp="0.95 0.99 0.001"/>
    <joint joint1="index_intermediate_joint" joint2="index_proximal_joint" polycoef="-0.04545 1.06399 0 0 0" solref="0.005 1" solimp="0.95 0.99 0.001"/>
    <joint joint1="middle_intermediate_joint" joint2="middle_proximal_joint" polycoef="-0.04545 1.06399 0 0 0" solref="0.005 1" solimp="0.95 0.99 0.001"/>
    <joint joint1="ring_intermediate_joint" joint2="ring_proximal_joint" polycoef="-0.04545 1.06399 0 0 0" solref="0.005 1" solimp="0.95 0.99 0.001"/>
    <joint joint1="pinky_intermediate_joint" joint2="pinky_proximal_joint" polycoef="-0.04545 1.06399 0 0 0" solref="0.005 1" solimp="0.95 0.99 0.001"/>
  </equality>

  <!-- Actuator force limits: the RH56's full scale, FORCE_ACT 1000 units, as force at each fingertip
       (configs/robots/inspire_right.yaml's hardware: per unit, index 7.5 N, middle 6.5, thumb 12.5,
       ring and little 7.0 at full scale), times each actuator's lever arm at its fingertip with the
       couplings applied and every actuator at mid-stroke (gen2real.rollout.twin.actuator_levers:
       thumb rotation 0.054 m, thumb bend 0.178, index 0.120, middle 0.126, ring 0.120, little
       0.103), rounded down. -->
  <actuator>
    <position name="thumb_yaw" class="inspire" joint="thumb_proximal_yaw_joint" ctrlrange="0 1.308" forcerange="-0.67 0.67"/>
    <position name="thumb_pitch" class="inspire" joint="thumb_proximal_pitch_joint" ctrlrange="0 0.6" forcerange="-2.22 2.22"/>
    <position name="index" class="inspire" joint="index_proximal_joint" ctrlrange="0 1.47" forcerange="-0.89 0.89"/>
    <position name="middle" class="inspire" joint="middle_proximal_joint" ctrlrange="0 1.47" forcerange="-0.81 0.81"/>
    <position name="ring" class="inspire" joint="ring_proximal_joint" ctrlrange="0 1.47" forcerange="-0.83 0.83"/>
    <position name="pinky" class="inspire" joint="pinky_proximal_joint" ctrlrange="0 1.47" forcerange="-0.72 0.72"/>
  </actuator>
</mujoco>
