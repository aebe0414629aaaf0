<!--
  Franka Emika Panda with the Franka Hand and a wrist depth camera, written for nbv_mj.

  Kinematics follow Franka's published modified Denavit-Hartenberg parameters (Craig):
  T_{i-1,i} = RotX(alpha) TransX(a) RotZ(q_i) TransZ(d), so each link body sits at
  pos = (a, -sin(alpha) d, cos(alpha) d) with euler = (alpha, 0, 0), rotating about its z.
    joint  a        d      alpha
    1      0        0.333  0
    2      0        0      -pi/2
    3      0        0.316  pi/2
    4      0.0825   0      pi/2
    5      -0.0825  0.384  -pi/2
    6      0        0      pi/2
    7      0.088    0      pi/2
    flange 0        0.107  0
  Collision geometry is simplified (capsules/cylinders), masses are Franka's published link
  masses, inertias follow from the geometry. Every arm body has gravcomp="1"; the joints are
  driven by stiff, damped position servos (ctrl = joint position setpoint, rad), clipped to
  Franka's joint torque limits. The hand (hand_common.xml + hand_body.xml, the same parts as
  hand.xml) is mounted on the flange rotated -45 deg
  about z, as on the real robot.
-->
<mujoco model="panda">
  <compiler angle="radian" autolimits="true"/>
  <option integrator="implicitfast" timestep="0.002"/>


  <default>
    <default class="panda">
      <geom type="capsule" contype="2" conaffinity="1" group="0" rgba="0.95 0.95 0.95 1"/>
      <joint type="hinge" axis="0 0 1" armature="0.1" damping="0.5"/>
      <position inheritrange="1"/>
      <default class="shoulder">
        <joint actuatorfrcrange="-87 87"/>
        <position kp="15000" kv="300" forcerange="-87 87"/>
      </default>
      <default class="upper">
        <joint actuatorfrcrange="-87 87"/>
        <position kp="8000" kv="140" forcerange="-87 87"/>
      </default>
      <default class="wrist">
        <joint actuatorfrcrange="-12 12"/>
        <position kp="3000" kv="40" forcerange="-12 12"/>
      </default>
      <default class="wrist7">
        <joint actuatorfrcrange="-12 12"/>
        <position kp="2000" kv="28" forcerange="-12 12"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="link0" childclass="panda">
      <geom name="link0_base" type="box" size="0.11 0.09 0.02" pos="-0.03 0 0.02" mass="1.5"/>
      <geom name="link0_column" type="cylinder" fromto="0 0 0 0 0 0.2" size="0.07" mass="1.4"/>
      <body name="link1" pos="0 0 0.333" gravcomp="1">
        <joint name="joint1" class="shoulder" range="-2.8973 2.8973"/>
        <geom name="link1_column" fromto="0 0 -0.19 0 0 0" size="0.06" mass="4.97"/>
        <body name="link2" euler="-1.5707963267948966 0 0" gravcomp="1">
          <joint name="joint2" class="shoulder" range="-1.7628 1.7628"/>
          <geom name="link2_housing" fromto="0 0 -0.06 0 0 0.06" size="0.06" mass="0.25"/>
          <geom name="link2_arm" fromto="0 0 0 0 -0.2 0" size="0.06" mass="0.397"/>
          <body name="link3" pos="0 -0.316 0" euler="1.5707963267948966 0 0" gravcomp="1">
            <joint name="joint3" class="upper" range="-2.8973 2.8973"/>
            <geom name="link3_arm" fromto="0 0 -0.12 0 0 0" size="0.06" mass="2.2"/>
            <geom name="link3_offset" fromto="0 0 0 0.0825 0 0" size="0.055" mass="1.029"/>
            <body name="link4" pos="0.0825 0 0" euler="1.5707963267948966 0 0" gravcomp="1">
              <joint name="joint4" class="upper" range="-3.0718 -0.0698"/>
              <geom name="link4_housing" fromto="0 0 -0.055 0 0 0.055" size="0.055" mass="2.0"/>
              <geom name="link4_offset" fromto="0 0 0 -0.0825 0.08 0" size="0.055" mass="1.588"/>
              <body name="link5" pos="-0.0825 0.384 0" euler="-1.5707963267948966 0 0" gravcomp="1">
                <joint name="joint5" class="wrist" range="-2.8973 2.8973"/>
                <geom name="link5_forearm" fromto="0 0 -0.3 0 0 -0.06" size="0.05" mass="1.226"/>
                <body name="link6" euler="1.5707963267948966 0 0" gravcomp="1">
                  <joint name="joint6" class="wrist" range="-0.0175 3.7525"/>
                  <geom name="link6_housing" fromto="0 0 -0.045 0 0 0.045" size="0.055" mass="1.0"/>
                  <geom name="link6_offset" fromto="0 0 0 0.088 0 0" size="0.045" mass="0.667"/>
                  <body name="link7" pos="0.088 0 0" euler="1.5707963267948966 0 0" gravcomp="1">
                    <joint name="joint7" class="wrist7" range="-2.8973 2.8973"/>
                    <geom name="link7_housing" fromto="0 0 -0.04 0 0 0.06" size="0.045" mass="0.5"/>
                    <geom name="link7_flange" type="cylinder" fromto="0 0 0.06 0 0 0.107" size="0.04"
                          mass="0.235"/>
                    <site name="flange" pos="0 0 0.107" size="0.005" group="3"/>
                    <body name="hand_mount" pos="0 0 0.107" euler="0 0 -0.7853981633974483" gravcomp="1">
                      <include file="hand_body.xml"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="actuator1" joint="joint1" class="shoulder"/>
    <position name="actuator2" joint="joint2" class="shoulder"/>
    <position name="actuator3" joint="joint3" class="upper"/>
    <position name="actuator4" joint="joint4" class="upper"/>
    <position name="actuator5" joint="joint5" class="wrist"/>
    <position name="actuator6" joint="joint6" class="wrist"/>
    <position name="actuator7" joint="joint7" class="wrist7"/>
  </actuator>

  <!-- After the arm's actuators, so actuator ids are arm 0-6, gripper 7. -->
  <include file="hand_common.xml"/>

  <keyframe>
    <key name="home" qpos="0 -1.062 0 -2.415 0 1.702 0.785 0.04 0.04"
         ctrl="0 -1.062 0 -2.415 0 1.702 0.785 0.08"/>
  </keyframe>
</mujoco>
