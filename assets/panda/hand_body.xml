<!--
  Franka Hand body tree (boxes from Franka's published collision model and dimensions, no meshes).
  Frame "hand": origin on the flange, z along the approach direction; the fingers slide along
  hand y (0 to 0.04 m each). Site "tcp": 0.1034 m along z between the fingertip pads,
  x = closing direction (hand y), z = approach. Camera "wrist_camera": a D435-like housing on
  the hand's +x side, optical centre 0.055 m off the TCP axis and 4.6 cm behind the TCP,
  looking along the approach direction (optical frame: x = hand y, y = -hand x, z = hand z;
  the fingers stay just outside its field of view). The intrinsics here are the 640x480
  fx = fy = 540 default with 10 um pixels; nbv_mj.sim.panda.set_camera_intrinsics changes them.
  Robot geoms have contype=2 conaffinity=1: they collide with the scene (contype=1 by
  default) but never with each other.
-->
<mujoco>
  <body name="hand" childclass="hand" gravcomp="1">
    <!-- The casing as Franka's collision model has it: 63 x 205 mm at the flange (z = 0-20 mm),
         40 x 205 mm below it down to the finger joints (z = 58.4 mm). The real hand's 35 x 200 mm
         finger rail (z = 58.4-66 mm) is left out: with it our weights, trained without it, lose
         29 points of clutter GSR and the authors' 1.7 (docs/authors_vgn.md). -->
    <geom name="hand_flange" size="0.0315 0.1025 0.01" pos="0 0 0.01" mass="0.27"/>
    <geom name="hand_palm" size="0.02 0.1025 0.0192" pos="0 0 0.0392" mass="0.33"/>
    <!-- D435-like housing (25 x 90 x 25 mm) on a bracket from the palm's +x face (x = 0.02). -->
    <geom name="camera_bracket" size="0.01125 0.02 0.0125" pos="0.03125 0 0.045" mass="0.03"/>
    <geom name="camera_housing" size="0.0125 0.045 0.0125" pos="0.055 0 0.045" mass="0.072"
          rgba="0.2 0.2 0.22 1"/>
    <camera name="wrist_camera" pos="0.055 0 0.0576" xyaxes="0 1 0 1 0 0"
            resolution="640 480" sensorsize="0.0064 0.0048" focalpixel="540 540"
            principalpixel="0 0"/>
    <site name="tcp" pos="0 0 0.1034" euler="0 0 1.5707963267948966" size="0.005" group="3"
          rgba="1 0 0 1"/>

    <!-- Each finger as Franka's published collision boxes (finger frame: z from the joint, y out
         from the inner face): the screw mount (22 x 15 x 20 mm, 11-26 mm out, z = 1-21 mm), the
         carriage sledge, the diagonal bar (30 deg) and the rubber tip, 17.5 wide x 18.5 tall x
         15.2 thick (z = 36-54.5 mm: hand z = 94.4-112.9 mm, about the TCP). Between the mount and
         the tip the inner face is open: nothing but the bar, 10-22 mm out. -->
    <body name="left_finger" pos="0 0 0.0584" gravcomp="1">
      <joint name="left_finger_joint" class="finger" axis="0 1 0"/>
      <geom name="left_finger_mount" size="0.011 0.0075 0.01" pos="0 0.0185 0.011" mass="0.006"/>
      <geom name="left_finger_sledge" size="0.011 0.0044 0.0019" pos="0 0.0068 0.0022" mass="0.001"/>
      <geom name="left_finger_bar" size="0.00875 0.0035 0.01175" pos="0 0.0159 0.02835"
            euler="0.5235987755982988 0 0" mass="0.002"/>
      <geom name="left_finger_pad" class="pad" size="0.00875 0.0076 0.00925" pos="0 0.0076 0.04525"
            mass="0.006"/>
    </body>
    <body name="right_finger" pos="0 0 0.0584" gravcomp="1">
      <joint name="right_finger_joint" class="finger" axis="0 -1 0"/>
      <geom name="right_finger_mount" size="0.011 0.0075 0.01" pos="0 -0.0185 0.011" mass="0.006"/>
      <geom name="right_finger_sledge" size="0.011 0.0044 0.0019" pos="0 -0.0068 0.0022" mass="0.001"/>
      <geom name="right_finger_bar" size="0.00875 0.0035 0.01175" pos="0 -0.0159 0.02835"
            euler="-0.5235987755982988 0 0" mass="0.002"/>
      <geom name="right_finger_pad" class="pad" size="0.00875 0.0076 0.00925" pos="0 -0.0076 0.04525"
            mass="0.006"/>
    </body>
  </body>
</mujoco>
