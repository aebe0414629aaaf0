<!--
  Franka Hand body tree (simplified boxes from Franka's published dimensions, no meshes).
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
    <!-- Palm: 63 x 205 x 58.4 mm up to the finger base. -->
    <geom name="hand_palm" size="0.0315 0.1025 0.0292" pos="0 0 0.0292" mass="0.6"/>
    <!-- D435-like housing (25 x 90 x 25 mm) on a bracket on the +x side of the palm. -->
    <geom name="camera_bracket" size="0.006 0.02 0.0125" pos="0.0365 0 0.045" mass="0.03"/>
    <geom name="camera_housing" size="0.0125 0.045 0.0125" pos="0.055 0 0.045" mass="0.072"
          rgba="0.2 0.2 0.22 1"/>
    <camera name="wrist_camera" pos="0.055 0 0.0576" xyaxes="0 1 0 1 0 0"
            resolution="640 480" sensorsize="0.0064 0.0048" focalpixel="540 540"
            principalpixel="0 0"/>
    <site name="tcp" pos="0 0 0.1034" euler="0 0 1.5707963267948966" size="0.005" group="3"
          rgba="1 0 0 1"/>

    <!-- Each finger: a 20 mm wide blade whose inner face sits 2 mm behind a 20 mm tall pad at
         the tip (pad z = 0.0934..0.1134 in the hand frame, centred on the TCP). -->
    <body name="left_finger" pos="0 0 0.0584" gravcomp="1">
      <joint name="left_finger_joint" class="finger" axis="0 1 0"/>
      <geom name="left_finger_blade" size="0.01 0.008 0.0275" pos="0 0.010 0.0275" mass="0.012"/>
      <geom name="left_finger_pad" class="pad" size="0.0095 0.002 0.01" pos="0 0.002 0.045"
            mass="0.003"/>
    </body>
    <body name="right_finger" pos="0 0 0.0584" gravcomp="1">
      <joint name="right_finger_joint" class="finger" axis="0 -1 0"/>
      <geom name="right_finger_blade" size="0.01 0.008 0.0275" pos="0 -0.010 0.0275" mass="0.012"/>
      <geom name="right_finger_pad" class="pad" size="0.0095 0.002 0.01" pos="0 -0.002 0.045"
            mass="0.003"/>
    </body>
  </body>
</mujoco>
