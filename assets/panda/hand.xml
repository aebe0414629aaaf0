<!--
  The Franka Hand with its wrist camera on its own, e.g. as a free-floating gripper for
  grasp-data generation (nbv_mj.sim.world.free_hand_spec adds the free joint and the mocap
  target). panda.xml includes the same two parts, so the hand is identical on the arm.
-->
<mujoco model="franka_hand">
  <compiler angle="radian" autolimits="true"/>
  <option integrator="implicitfast" timestep="0.002"/>
  <include file="hand_common.xml"/>
  <worldbody>
    <include file="hand_body.xml"/>
  </worldbody>
</mujoco>
