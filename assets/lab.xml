<!--
  The lab: floor, two 380 W fans (paper Experiment II: at [0, -1, -1] and [0, 1, -1] m in the paper's
  z-down inertial frame, i.e. 1 m to each side of the hover point, at the vehicle's height) and the
  aerial manipulator. Fans are mocap bodies: the mission places and aims them; their wind is computed
  in sim/disturbances.py (a jet falling with distance, with turbulence), not by MuJoCo.
-->
<mujoco model="lab">
  <include file="aerial_manipulator.xml"/>
  <visual>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.82 0.82 0.8" rgb2="0.72 0.72 0.7"/>
    <material name="floor" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" diffuse="0.7 0.7 0.7"/>
    <geom name="floor" type="plane" size="4 4 0.05" material="floor"/>
    <!-- fan i: the body's +x axis is the jet direction -->
    <body name="fan_0" mocap="true" pos="0 -1 1" quat="0.7071068 0 0 0.7071068">
      <geom name="fan_0_housing" class="visual" type="cylinder" size="0.22 0.06" quat="0.7071068 0 0.7071068 0" rgba="0.3 0.3 0.35 0.9"/>
      <geom name="fan_0_stand" class="visual" type="cylinder" fromto="0 0 -0.22 0 0 -1" size="0.02" rgba="0.3 0.3 0.35 1"/>
    </body>
    <body name="fan_1" mocap="true" pos="0 1 1" quat="0.7071068 0 0 -0.7071068">
      <geom name="fan_1_housing" class="visual" type="cylinder" size="0.22 0.06" quat="0.7071068 0 0.7071068 0" rgba="0.3 0.3 0.35 0.9"/>
      <geom name="fan_1_stand" class="visual" type="cylinder" fromto="0 0 -0.22 0 0 -1" size="0.02" rgba="0.3 0.3 0.35 1"/>
    </body>
  </worldbody>
</mujoco>
