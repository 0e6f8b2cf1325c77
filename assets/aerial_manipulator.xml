<!--
  Aerial manipulator: X-configuration quadrotor (Sunnysky 3510-class motors, 12" props) with a
  4-joint serial arm (OpenMANIPULATOR-X geometry, paper Table II) and a two-finger parallel gripper.

  Frames (see control/frames.py, which owns every convention):
    world  : MuJoCo z-up.            body "uav": x forward, y left, z up (FLU), origin = the
             platform's reference point P_b (rotor centre; the mocap marker frame).
    F_Delta: the paper's arm-base frame, z-down: x forward, y right, z down. It sits at
             P_Delta = [0.11, 0, 0.03] m (paper body frame, z-down), i.e. [0.11, 0, -0.03] m in FLU,
             rotated by pi about x. Every arm position below is written in F_Delta exactly as
             Table II prints it.

  Mass budget [kg] (documented in README "The model"):
    centre plate + electronics 0.55, rotor arms 4 x 0.05, motors 4 x 0.11, guards 4 x 0.035,
    outer frame + legs 0.20, battery 0.60 (rear), arm mount 0.08     -> platform 2.21
    arm links 0.210 / 0.146 / 0.138 / 0.236 (link 4 includes the fingers) -> arm 0.730
-->
<mujoco model="aerial_manipulator">
  <compiler angle="radian" autolimits="true" inertiafromgeom="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81" density="0" viscosity="0"/>

  <default>
    <geom contype="1" conaffinity="1" friction="0.9 0.01 0.001" solref="0.004 1" solimp="0.95 0.99 0.001"/>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2" mass="0"/>
    </default>
    <default class="servo">
      <!-- DYNAMIXEL XM430-W350 position loop: stall torque 4.1 N.m as the force limit; per-joint kp/kv
           (on the actuators below, as per-joint P/D gains are set on the real arm) give a closed-loop
           bandwidth of about 7 Hz with under 1 dB of peaking, measured by `amc analyze servo`.
           Reflected rotor inertia of the 353.5:1 gearbox as armature, gearbox viscous and Coulomb
           friction as damping/frictionloss. -->
      <joint armature="0.0035" damping="0.02" frictionloss="0.01"/>
      <position kp="12" kv="0.35" forcerange="-4.1 4.1"/>
    </default>
    <default class="finger">
      <!-- each finger's inner face sits at its joint position from the tool axis: the opening is
           the sum of the two joints; closing on an 11 mm pen leaves 5.5 mm of squeeze per side -->
      <joint type="slide" armature="0.002" damping="2" range="0 0.025"/>
      <position kp="400" kv="8" forcerange="-8 8" ctrlrange="0 0.025"/>
    </default>
    <default class="rotor">
      <!-- thrust [N] after a first-order motor lag (tau 40 ms); yaw reaction torque 0.016 N.m per N -->
      <general dyntype="filterexact" dynprm="0.04" gaintype="fixed" gainprm="1" biastype="none"
               ctrlrange="0 18" actrange="0 18"/>
    </default>
  </default>

  <worldbody>
    <body name="uav" pos="0 0 1.0">
      <freejoint name="uav_free"/>
      <site name="imu" pos="0 0 0.01" size="0.005"/>
      <site name="mocap_marker" pos="0 0 0" size="0.004"/>
      <site name="rotor_fr" pos="0.177 -0.177 0.035" size="0.005"/>
      <site name="rotor_fl" pos="0.177 0.177 0.035" size="0.005"/>
      <site name="rotor_rl" pos="-0.177 0.177 0.035" size="0.005"/>
      <site name="rotor_rr" pos="-0.177 -0.177 0.035" size="0.005"/>
      <!-- airframe -->
      <geom name="plate" type="box" size="0.09 0.07 0.015" mass="0.55" rgba="0.2 0.2 0.22 1"/>
      <geom name="arm_fr" type="capsule" fromto="0.04 -0.04 0 0.177 -0.177 0" size="0.011" mass="0.05" rgba="0.15 0.15 0.15 1"/>
      <geom name="arm_fl" type="capsule" fromto="0.04 0.04 0 0.177 0.177 0" size="0.011" mass="0.05" rgba="0.15 0.15 0.15 1"/>
      <geom name="arm_rl" type="capsule" fromto="-0.04 0.04 0 -0.177 0.177 0" size="0.011" mass="0.05" rgba="0.15 0.15 0.15 1"/>
      <geom name="arm_rr" type="capsule" fromto="-0.04 -0.04 0 -0.177 -0.177 0" size="0.011" mass="0.05" rgba="0.15 0.15 0.15 1"/>
      <geom name="motor_fr" type="cylinder" pos="0.177 -0.177 0.015" size="0.021 0.015" mass="0.11" rgba="0.6 0.1 0.1 1"/>
      <geom name="motor_fl" type="cylinder" pos="0.177 0.177 0.015" size="0.021 0.015" mass="0.11" rgba="0.6 0.1 0.1 1"/>
      <geom name="motor_rl" type="cylinder" pos="-0.177 0.177 0.015" size="0.021 0.015" mass="0.11" rgba="0.6 0.1 0.1 1"/>
      <geom name="motor_rr" type="cylinder" pos="-0.177 -0.177 0.015" size="0.021 0.015" mass="0.11" rgba="0.6 0.1 0.1 1"/>
      <!-- propeller guards: solid discs for collision (the arm must stay below the propellers) -->
      <geom name="guard_fr" type="cylinder" pos="0.177 -0.177 0.035" size="0.17 0.012" mass="0.035" rgba="0.8 0.8 0.85 0.25"/>
      <geom name="guard_fl" type="cylinder" pos="0.177 0.177 0.035" size="0.17 0.012" mass="0.035" rgba="0.8 0.8 0.85 0.25"/>
      <geom name="guard_rl" type="cylinder" pos="-0.177 0.177 0.035" size="0.17 0.012" mass="0.035" rgba="0.8 0.8 0.85 0.25"/>
      <geom name="guard_rr" type="cylinder" pos="-0.177 -0.177 0.035" size="0.17 0.012" mass="0.035" rgba="0.8 0.8 0.85 0.25"/>
      <geom name="prop_fr" class="visual" type="cylinder" pos="0.177 -0.177 0.035" size="0.1525 0.002" rgba="0.1 0.1 0.1 0.5"/>
      <geom name="prop_fl" class="visual" type="cylinder" pos="0.177 0.177 0.035" size="0.1525 0.002" rgba="0.1 0.1 0.1 0.5"/>
      <geom name="prop_rl" class="visual" type="cylinder" pos="-0.177 0.177 0.035" size="0.1525 0.002" rgba="0.1 0.1 0.1 0.5"/>
      <geom name="prop_rr" class="visual" type="cylinder" pos="-0.177 -0.177 0.035" size="0.1525 0.002" rgba="0.1 0.1 0.1 0.5"/>
      <!-- outer frame: a square ring at the rotor plane plus four legs; the arm must stay inside it -->
      <geom name="frame_front" type="capsule" fromto="0.45 -0.45 0.0 0.45 0.45 0.0" size="0.006" mass="0.03" rgba="0.3 0.5 0.8 1"/>
      <geom name="frame_rear" type="capsule" fromto="-0.45 -0.45 0.0 -0.45 0.45 0.0" size="0.006" mass="0.03" rgba="0.3 0.5 0.8 1"/>
      <geom name="frame_left" type="capsule" fromto="-0.45 0.45 0.0 0.45 0.45 0.0" size="0.006" mass="0.03" rgba="0.3 0.5 0.8 1"/>
      <geom name="frame_right" type="capsule" fromto="-0.45 -0.45 0.0 0.45 -0.45 0.0" size="0.006" mass="0.03" rgba="0.3 0.5 0.8 1"/>
      <geom name="strut_fr" type="capsule" fromto="0.06 -0.05 0 0.45 -0.45 0.0" size="0.005" mass="0.01" rgba="0.3 0.5 0.8 1"/>
      <geom name="strut_rl" type="capsule" fromto="-0.06 0.05 0 -0.45 0.45 0.0" size="0.005" mass="0.01" rgba="0.3 0.5 0.8 1"/>
      <geom name="leg_fr" type="capsule" fromto="0.45 -0.45 0.0 0.45 -0.45 -0.45" size="0.006" mass="0.015" rgba="0.3 0.5 0.8 1"/>
      <geom name="leg_fl" type="capsule" fromto="0.45 0.45 0.0 0.45 0.45 -0.45" size="0.006" mass="0.015" rgba="0.3 0.5 0.8 1"/>
      <geom name="leg_rl" type="capsule" fromto="-0.45 0.45 0.0 -0.45 0.45 -0.45" size="0.006" mass="0.015" rgba="0.3 0.5 0.8 1"/>
      <geom name="leg_rr" type="capsule" fromto="-0.45 -0.45 0.0 -0.45 -0.45 -0.45" size="0.006" mass="0.015" rgba="0.3 0.5 0.8 1"/>
      <!-- battery at the rear, partially compensating the arm's CoM shift (paper Section III-B) -->
      <geom name="battery" type="box" pos="-0.12 0 -0.04" size="0.075 0.036 0.025" mass="0.60" rgba="0.9 0.7 0.1 1"/>
      <!-- arm mount (joint-1 servo and bracket) -->
      <geom name="arm_mount" type="box" pos="0.11 0 -0.024" size="0.02 0.017 0.009" mass="0.08" rgba="0.25 0.25 0.25 1"/>
      <site name="arm_base" pos="0.11 0 -0.03" quat="0 1 0 0" size="0.006" rgba="1 0 0 1"/>

      <!-- ======== the arm, written in F_Delta (z down) ======== -->
      <body name="link1" pos="0.11 0 -0.03" quat="0 1 0 0">
        <joint name="joint1" class="servo" type="hinge" axis="0 0 1" pos="0 0 0.077" range="-2.6 2.6"/>
        <geom name="link1_shaft" type="cylinder" fromto="0 0 0.005 0 0 0.055" size="0.012" mass="0.09" rgba="0.85 0.85 0.9 1"/>
        <geom name="link1_servo" type="box" pos="0 0 0.077" size="0.017 0.0143 0.014" mass="0.12" rgba="0.1 0.1 0.1 1"/>
        <body name="link2" pos="0 0 0.077">
          <joint name="joint2" class="servo" type="hinge" axis="0 1 0" pos="0 0 0" range="-1.2 1.7"/>
          <geom name="link2_bar" type="capsule" fromto="0.002 0 0.022 0.022 0 0.105" size="0.011" mass="0.064" rgba="0.85 0.85 0.9 1"/>
          <geom name="link2_servo" type="box" pos="0.024 0 0.128" size="0.014 0.0143 0.017" mass="0.082" rgba="0.1 0.1 0.1 1"/>
          <body name="link3" pos="0.024 0 0.128">
            <joint name="joint3" class="servo" type="hinge" axis="0 1 0" pos="0 0 0" range="-1.6 1.5"/>
            <geom name="link3_bar" type="capsule" fromto="0.024 0 0 0.100 0 0" size="0.011" mass="0.056" rgba="0.85 0.85 0.9 1"/>
            <geom name="link3_servo" type="box" pos="0.124 0 0" size="0.017 0.0143 0.014" mass="0.082" rgba="0.1 0.1 0.1 1"/>
            <body name="link4" pos="0.124 0 0">
              <joint name="joint4" class="servo" type="hinge" axis="0 1 0" pos="0 0 0" range="-1.8 1.9"/>
              <geom name="link4_bar" type="capsule" fromto="0.02 0 0 0.055 0 0" size="0.011" mass="0.04" rgba="0.85 0.85 0.9 1"/>
              <geom name="gripper_servo" type="box" pos="0.07 0 0" size="0.014 0.02 0.012" mass="0.11" rgba="0.1 0.1 0.1 1"/>
              <geom name="gripper_palm" type="box" pos="0.087 0 0" size="0.003 0.028 0.01" mass="0.026" rgba="0.3 0.3 0.3 1"/>
              <!-- end-effector point: 0.126 m beyond joint 4 along the tool axis (x of F_Delta at q = 0) -->
              <site name="ee" pos="0.126 0 0" size="0.004" rgba="0 1 0 1"/>
              <body name="finger_right" pos="0.108 0 0">
                <joint name="finger_right" class="finger" axis="0 1 0"/>
                <geom name="finger_right_pad" type="box" pos="0 0.004 0" size="0.02 0.004 0.009" mass="0.03" rgba="0.7 0.3 0.1 1" friction="1.2 0.02 0.002" condim="4"/>
              </body>
              <body name="finger_left" pos="0.108 0 0">
                <joint name="finger_left" class="finger" axis="0 -1 0"/>
                <geom name="finger_left_pad" type="box" pos="0 -0.004 0" size="0.02 0.004 0.009" mass="0.03" rgba="0.7 0.3 0.1 1" friction="1.2 0.02 0.002" condim="4"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- neighbouring links touch at their servo horns by design, not by collision -->
    <exclude body1="uav" body2="link1"/>
    <exclude body1="link1" body2="link3"/>
    <exclude body1="link2" body2="link4"/>
    <exclude body1="link4" body2="finger_left"/>
    <exclude body1="link4" body2="finger_right"/>
    <exclude body1="finger_left" body2="finger_right"/>
  </contact>

  <actuator>
    <!-- rotor i: +z thrust in the body frame and yaw reaction torque; CCW props push -z torque -->
    <general name="rotor_fr" class="rotor" site="rotor_fr" gear="0 0 1 0 0 -0.016"/>
    <general name="rotor_fl" class="rotor" site="rotor_fl" gear="0 0 1 0 0 0.016"/>
    <general name="rotor_rl" class="rotor" site="rotor_rl" gear="0 0 1 0 0 -0.016"/>
    <general name="rotor_rr" class="rotor" site="rotor_rr" gear="0 0 1 0 0 0.016"/>
    <position name="servo1" class="servo" joint="joint1" ctrlrange="-2.6 2.6" kp="28" kv="0.8"/>
    <position name="servo2" class="servo" joint="joint2" ctrlrange="-1.2 1.7" kp="60" kv="1.6"/>
    <position name="servo3" class="servo" joint="joint3" ctrlrange="-1.6 1.5" kp="35" kv="0.9"/>
    <position name="servo4" class="servo" joint="joint4" ctrlrange="-1.8 1.9" kp="15" kv="0.35"/>
    <position name="finger_right" class="finger" joint="finger_right"/>
    <position name="finger_left" class="finger" joint="finger_left"/>
  </actuator>

  <sensor>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accel" site="imu"/>
  </sensor>
</mujoco>
