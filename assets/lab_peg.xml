<!--
  The peg-in-hole lab (paper Experiment IV): the lab of lab.xml (floor, fans, the aerial
  manipulator) plus the task objects, placed where the arm works in its "L" pose with the tool
  horizontal from the hover point [0, 0, 1] m (F_Delta x 0.22 m ahead, y -/+0.06 m, the grasp point
  0.20 m below the arm base): there the joints keep about 1 rad from their limits and the safe
  workspace 4 cm of margin over the 0.16..0.28 m of depth the task and the UAV's +-4 cm of height
  wander need (with the tool pointing down, joint 4's limit and the arm's reach leave a band of
  6 cm, which the UAV's wander used up). The gripper comes down over the standing pen, whose top
  passes up through the slot between the finger pads, and closes 18 mm below the top:

  - a pen, 11 mm in diameter, 140 mm long, 10 g, standing on the flat top plate of a bracket at
    world [0.33, 0.06], its lower end at z = 0.648 m (its top at 0.788 m);
  - a hollow cylinder with a 20 mm bore, 60 mm deep, on a stand at world [0.33, -0.06], its rim
    at z = 0.638 m (10 mm below the bracket's top) and the bore floor (the stand's top plate) at
    0.578 m. MuJoCo collides meshes by their convex hulls, so the wall is 20 boxes (4 mm thick,
    60 mm tall) whose inner faces are the sides of a regular 20-gon with a 10 mm inscribed radius.

  The pen leaves 4.5 mm of play per side in the bore: a pen 4 mm off the bore axis goes in, one
  6 mm off lands on the rim (tests/sim/test_task.py drops it both ways). Contacts are stiff
  (solref 4 ms, the MJCF timestep is 1 ms) so under the arm's push a penetration stays well below
  the 0.5 mm of play that is left at 4 mm; the wall's friction is lower than the fingers' so a
  pen pressed into the bore slides down the wall rather than jamming. sim/task.py reads the
  geometry below by name (pen, pen_tip, hole_rim, hole_wall_*, custom numerics hole_*).
-->
<mujoco model="lab_peg">
  <include file="lab.xml"/>
  <!-- elliptic friction cones with a high impratio, as MuJoCo advises for grasping: with the default
       pyramidal cone the squeezed pen crept down the pads by mm over a few seconds -->
  <option cone="elliptic" impratio="10"/>
  <default>
    <default class="peg_wall">
      <geom type="box" friction="0.4 0.005 0.0005" condim="3" rgba="0.75 0.75 0.78 1"/>
    </default>
    <default class="peg_stand">
      <geom type="box" friction="0.9 0.01 0.001" rgba="0.45 0.35 0.25 1"/>
    </default>
  </default>
  <custom>
    <numeric name="hole_bore_radius" data="0.010"/>
    <numeric name="hole_depth" data="0.060"/>
    <numeric name="hole_outer_radius" data="0.014"/>
  </custom>
  <worldbody>
    <!-- the flat bracket the pen stands on -->
    <body name="bracket" pos="0.33 0.06 0.648">
      <geom name="bracket_plate" class="peg_stand" pos="0 0 -0.004" size="0.025 0.025 0.004"/>
      <geom name="bracket_post" class="peg_stand" pos="0 0 -0.328" size="0.008 0.008 0.320"/>
      <site name="bracket_top" pos="0 0 0" size="0.003"/>
    </body>
    <!-- the pen: free, held by contact and friction alone -->
    <body name="pen" pos="0.33 0.06 0.718">
      <freejoint name="pen_free"/>
      <geom name="pen" type="cylinder" size="0.0055 0.07" mass="0.01" friction="0.8 0.05 0.001" condim="4"
            rgba="0.1 0.3 0.9 1"/>
      <site name="pen_tip" pos="0 0 -0.07" size="0.002" rgba="1 0 0 1"/>
      <site name="pen_top" pos="0 0 0.07" size="0.002" rgba="1 0 0 1"/>
    </body>
    <!-- the hollow cylinder on its stand; the body origin is the rim centre -->
    <body name="hole" pos="0.33 -0.06 0.638">
      <site name="hole_rim" pos="0 0 0" size="0.002" rgba="0 1 0 1"/>
      <geom name="hole_wall_00" class="peg_wall" pos="0.012000 0.000000 -0.0300" euler="0 0 0.000000" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_01" class="peg_wall" pos="0.011413 0.003708 -0.0300" euler="0 0 0.314159" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_02" class="peg_wall" pos="0.009708 0.007053 -0.0300" euler="0 0 0.628319" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_03" class="peg_wall" pos="0.007053 0.009708 -0.0300" euler="0 0 0.942478" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_04" class="peg_wall" pos="0.003708 0.011413 -0.0300" euler="0 0 1.256637" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_05" class="peg_wall" pos="0.000000 0.012000 -0.0300" euler="0 0 1.570796" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_06" class="peg_wall" pos="-0.003708 0.011413 -0.0300" euler="0 0 1.884956" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_07" class="peg_wall" pos="-0.007053 0.009708 -0.0300" euler="0 0 2.199115" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_08" class="peg_wall" pos="-0.009708 0.007053 -0.0300" euler="0 0 2.513274" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_09" class="peg_wall" pos="-0.011413 0.003708 -0.0300" euler="0 0 2.827433" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_10" class="peg_wall" pos="-0.012000 0.000000 -0.0300" euler="0 0 3.141593" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_11" class="peg_wall" pos="-0.011413 -0.003708 -0.0300" euler="0 0 3.455752" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_12" class="peg_wall" pos="-0.009708 -0.007053 -0.0300" euler="0 0 3.769911" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_13" class="peg_wall" pos="-0.007053 -0.009708 -0.0300" euler="0 0 4.084070" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_14" class="peg_wall" pos="-0.003708 -0.011413 -0.0300" euler="0 0 4.398230" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_15" class="peg_wall" pos="-0.000000 -0.012000 -0.0300" euler="0 0 4.712389" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_16" class="peg_wall" pos="0.003708 -0.011413 -0.0300" euler="0 0 5.026548" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_17" class="peg_wall" pos="0.007053 -0.009708 -0.0300" euler="0 0 5.340708" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_18" class="peg_wall" pos="0.009708 -0.007053 -0.0300" euler="0 0 5.654867" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_wall_19" class="peg_wall" pos="0.011413 -0.003708 -0.0300" euler="0 0 5.969026" size="0.0020 0.002217 0.0300"/>
      <geom name="hole_floor" class="peg_stand" pos="0 0 -0.064" size="0.025 0.025 0.004"/>
      <geom name="hole_post" class="peg_stand" pos="0 0 -0.353" size="0.008 0.008 0.285"/>
    </body>
  </worldbody>
</mujoco>
