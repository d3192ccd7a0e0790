"""A simulated kick: sim_node, optimizer and monitor, with their parameter files.

    ros2 launch kick_ros kick.launch.py [preset:=quick] [case:=impact] [plan_file:=PATH]
        [real_time_factor:=0.0] [use_rsp:=false]

The monitor and the optimiser run on sim time (sim_node publishes /clock). Parameters come
from share/kick_ros/config/{sim_node,optimizer_node,monitor}.yaml (and robot.yaml for the
simulator and the optimiser: the leg); the arguments above override a few. With use_rsp:=true a robot_state_publisher publishes the leg's TF from
/joint_states and urdf/kick_leg.urdf (needs the robot_state_publisher package).
For users without launch: ``ros2 run kick_ros bringup`` starts the same three nodes in one
process, and ``kick run`` executes and records one kick.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory("kick_ros")
    config = os.path.join(share, "config")
    with open(os.path.join(share, "urdf", "kick_leg.urdf")) as fh:
        urdf = fh.read()
    args = [
        DeclareLaunchArgument("preset", default_value="quick",
                              description="optimiser preset (quick or paper)"),
        DeclareLaunchArgument("case", default_value="impact",
                              description="impact (Case 1) or push (Case 2)"),
        DeclareLaunchArgument("plan_file", default_value="",
                              description="run this plan instead of optimising"),
        DeclareLaunchArgument("real_time_factor", default_value="0.0",
                              description="sim_node real-time factor (0 = lockstep: every "
                                          "control period waits for its command)"),
        DeclareLaunchArgument("use_rsp", default_value="false",
                              description="also start robot_state_publisher with the URDF"),
    ]
    sim = Node(package="kick_ros", executable="sim_node", name="sim_node", output="screen",
               parameters=[os.path.join(config, "robot.yaml"),
                           os.path.join(config, "sim_node.yaml"), {
                   "real_time_factor": ParameterValue(LaunchConfiguration("real_time_factor"),
                                                      value_type=float)}])
    optimizer = Node(package="kick_ros", executable="optimizer", name="optimizer",
                     output="screen",
                     parameters=[os.path.join(config, "robot.yaml"),
                                 os.path.join(config, "optimizer_node.yaml"), {
                         "use_sim_time": True,
                         "preset": LaunchConfiguration("preset"),
                         "case": LaunchConfiguration("case"),
                         "plan_file": LaunchConfiguration("plan_file")}])
    monitor = Node(package="kick_ros", executable="monitor", name="monitor", output="screen",
                   parameters=[os.path.join(config, "monitor.yaml"), {"use_sim_time": True}])
    rsp = Node(package="robot_state_publisher", executable="robot_state_publisher",
               output="screen", condition=IfCondition(LaunchConfiguration("use_rsp")),
               parameters=[{"robot_description": urdf, "use_sim_time": True}])
    return LaunchDescription([*args, monitor, sim, optimizer, rsp])
