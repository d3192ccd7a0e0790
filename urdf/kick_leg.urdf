<?xml version="1.0"?>
<!--
  The kicking leg of shared/design/model.md for robot_state_publisher, RViz and Foxglove.
  Planar: x along the wall, y away from it (the wall is y = 0), z out of the plane.
  Tree from the wall: rail (prismatic, y = torso height y4 in m) -> torso -> hip -> thigh
  -> knee -> shank (lower leg) -> ankle -> foot -> toe (fixed). The revolute joints are
  continuous about +z and their positions are the relative angles of /joint_states
  (theta_ankle = phi1 - phi2, theta_knee = phi2 - phi3, theta_hip = phi3, rad): a frame's
  rotation is the absolute angle phi_i of its body, measured from +y counter-clockwise.
  Each body frame sits at its upper joint (the torso's at the hip O_4) and the body
  extends along its -y axis to the next joint, so the toe is at
  (sum l_i sin phi_i, y4 - sum l_i cos phi_i). Lengths [0.07, 0.3, 0.3, 0.2] m, masses
  [0.4, 1.58, 1.58, 1.42] kg, uniform bars (COG at mid-length, I = m l^2 / 12): the defaults of
  kick_ros.core.params.RobotParams (test/test_sim_node.py checks the two agree).
-->
<robot name="kick_leg">
  <link name="wall">
    <visual>
      <origin xyz="0 -0.005 0" rpy="0 0 0"/>
      <geometry><box size="1.2 0.01 0.05"/></geometry>
      <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
    </visual>
  </link>
  <link name="torso">
    <inertial>
      <origin xyz="0 0.1 0" rpy="0 0 0"/>
      <mass value="1.42"/>
      <inertia ixx="0.00473333" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="0.00473333"/>
    </inertial>
    <visual>
      <origin xyz="0 0.1 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.2 0.02"/></geometry>
      <material name="torso_blue"><color rgba="0.2 0.4 0.9 1"/></material>
    </visual>
  </link>

  <joint name="rail" type="prismatic">
    <parent link="wall"/>
    <child link="torso"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-10" upper="10" effort="0" velocity="100"/>
  </joint>
  <link name="thigh">
    <inertial>
      <origin xyz="0 -0.15 0" rpy="0 0 0"/>
      <mass value="1.58"/>
      <inertia ixx="0.01185" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="0.01185"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.15 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.3 0.02"/></geometry>
      <material name="thigh_blue"><color rgba="0.2 0.4 0.9 1"/></material>
    </visual>
  </link>

  <joint name="hip" type="continuous">
    <parent link="torso"/>
    <child link="thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="shank">
    <inertial>
      <origin xyz="0 -0.15 0" rpy="0 0 0"/>
      <mass value="1.58"/>
      <inertia ixx="0.01185" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="0.01185"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.15 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.3 0.02"/></geometry>
      <material name="shank_blue"><color rgba="0.2 0.4 0.9 1"/></material>
    </visual>
  </link>

  <joint name="knee" type="continuous">
    <parent link="thigh"/>
    <child link="shank"/>
    <origin xyz="0 -0.3 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="foot">
    <inertial>
      <origin xyz="0 -0.035 0" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.000163333" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="0.000163333"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.035 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.07 0.02"/></geometry>
      <material name="foot_blue"><color rgba="0.2 0.4 0.9 1"/></material>
    </visual>
  </link>

  <joint name="ankle" type="continuous">
    <parent link="shank"/>
    <child link="foot"/>
    <origin xyz="0 -0.3 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="toe"/>
  <joint name="toe_fixed" type="fixed">
    <parent link="foot"/>
    <child link="toe"/>
    <origin xyz="0 -0.07 0" rpy="0 0 0"/>
  </joint>
</robot>
