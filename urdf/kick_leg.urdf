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
  Limits: effort = the monitor's and motors.yaml's torque_limit_nm (10 N m), velocity =
  the drivers' velocity range v_max_radps (250 rad/s; the best Case 1 kick spins the
  ankle to 212 rad/s); test/test_ros2_control.py checks they agree.
  The <ros2_control> block at the end describes the same contract for a ros2_control
  stack (config/controllers.yaml, launch/hardware.launch.py); its hardware plugin is a
  C++ class this package does not provide (README, "Hardware").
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
    <limit effort="10" velocity="250"/>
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
    <limit effort="10" velocity="250"/>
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
    <limit effort="10" velocity="250"/>
  </joint>
  <link name="toe"/>
  <joint name="toe_fixed" type="fixed">
    <parent link="foot"/>
    <child link="toe"/>
    <origin xyz="0 -0.07 0" rpy="0 0 0"/>
  </joint>

  <!-- ros2_control: effort commands for the three motors, position/velocity/effort
       states, the rail (an encoder) state only, the toe force sensor's force. -->
  <ros2_control name="kick_leg" type="system">
    <hardware>
      <!-- Not provided by kick_ros: a lab's C++ SystemInterface for its MIT-mode CAN
           drivers (the protocol of kick_ros/hardware/protocol.py, the motors of
           config/motors.yaml). mock_components/GenericSystem runs the stack dry. -->
      <plugin>kick_leg_hardware/MitCanSystem</plugin>
      <param name="motors_file">config/motors.yaml</param>
      <param name="rail_can_id">16</param>
      <param name="toe_force_can_id">17</param>
    </hardware>
    <joint name="ankle">
      <command_interface name="effort">
        <param name="min">-10</param>
        <param name="max">10</param>
      </command_interface>
      <state_interface name="position"/>
      <state_interface name="velocity"/>
      <state_interface name="effort"/>
    </joint>
    <joint name="knee">
      <command_interface name="effort">
        <param name="min">-10</param>
        <param name="max">10</param>
      </command_interface>
      <state_interface name="position"/>
      <state_interface name="velocity"/>
      <state_interface name="effort"/>
    </joint>
    <joint name="hip">
      <command_interface name="effort">
        <param name="min">-10</param>
        <param name="max">10</param>
      </command_interface>
      <state_interface name="position"/>
      <state_interface name="velocity"/>
      <state_interface name="effort"/>
    </joint>
    <joint name="rail">
      <state_interface name="position"/>
      <state_interface name="velocity"/>
      <state_interface name="effort"/>
    </joint>
    <sensor name="toe_force">
      <state_interface name="force.x"/>
      <state_interface name="force.y"/>
      <state_interface name="force.z"/>
      <param name="frame_id">wall</param>
    </sensor>
  </ros2_control>
</robot>
