<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>kick_ros</name>
  <version>0.1.0</version>
  <description>Impact kicks of a four-link leg: stiff-contact simulation, differential-evolution optimiser and a ROS 2 node stack (simulator, optimiser, safety monitor, MCAP recording).</description>
  <maintainer email="kick-ros@example.org">kick_ros developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages the code and the launch files import -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>robot_state_publisher</exec_depend>

  <!-- Python packages, by their rosdep keys (ros/rosdistro rosdep/python.yaml) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- mcap has no key of its own; mcap-ros2-support (pip) installs it -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <exec_depend>python3-msgpack</exec_depend>
  <!-- dask.distributed (kick sweep on a cluster) has no rosdep key: pip install 'kick_ros[dist]' -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
