<!--
  Franka Hand: defaults and the non-tree elements (contact exclusion, width tendon, finger
  coupling, gripper actuator). Included by hand.xml (standalone hand) and panda.xml (arm), so
  both models use the identical hand. The body tree is in hand_body.xml.
-->
<mujoco>
  <!-- Finger damping sets the closing speed (force / damping: 0.1 m/s per finger at 20 N);
       armature (reflected drive inertia) keeps damping * timestep / inertia small, which
       the stiff pad contacts need to settle instead of chattering. -->
  <default>
    <default class="hand">
      <geom type="box" contype="2" conaffinity="1" group="0" rgba="0.9 0.9 0.9 1"
            friction="1 0.005 0.0001"/>
      <default class="pad">
        <geom condim="4" friction="1 0.01 0.0001" solref="0.01 1" solimp="0.95 0.99 0.001"
              priority="1" rgba="0.15 0.15 0.15 1"/>
      </default>
      <default class="finger">
        <joint type="slide" range="0 0.04" damping="200" armature="0.3" solreflimit="0.004 1"
               solimplimit="0.99 0.999 0.001"/>
      </default>
    </default>
  </default>

  <contact>
    <exclude body1="left_finger" body2="right_finger"/>
  </contact>

  <tendon>
    <!-- Opening width (m) = left + right finger travel. -->
    <fixed name="finger_width">
      <joint joint="left_finger_joint" coef="1"/>
      <joint joint="right_finger_joint" coef="1"/>
    </fixed>
  </tendon>

  <equality>
    <!-- The real hand couples the fingers mechanically: keep them symmetric. -->
    <joint name="finger_coupling" joint1="right_finger_joint" joint2="left_finger_joint"
           polycoef="0 1 0 0 0" solref="0.004 1"/>
  </equality>

  <actuator>
    <!-- Force-limited width servo: ctrl = target opening width (m). The force on each finger is
         clipped to forcerange, so commanding a width below the object's closes with a constant
         force (the grasp force; 70 N is the hand's maximum). See nbv_mj.sim.panda. -->
    <general name="gripper" tendon="finger_width" ctrlrange="-0.02 0.08" forcerange="-20 20"
             gainprm="10000" biasprm="0 -10000 -100" gaintype="fixed" biastype="affine"/>
  </actuator>
</mujoco>
