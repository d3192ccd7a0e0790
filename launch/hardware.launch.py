"""The physical leg: its drivers, the monitor and the optimizer on the wall clock.

    ros2 launch kick_ros hardware.launch.py [driver:=ros2_control|motor_bridge]
        [plan_file:=PATH] [case:=impact] [preset:=quick]

driver:=ros2_control (default): controller_manager with config/controllers.yaml and the
URDF's <ros2_control> block (its hardware plugin is the lab's own C++ class), spawners for
joint_state_broadcaster, effort_controller and toe_force, robot_state_publisher.
driver:=motor_bridge: kick_ros's Python motor_bridge (config/motors.yaml) instead, the plan
executed by the bridge's clock (timed, as kick run --hardware).
Both: monitor and optimizer, use_sim_time false. The node list is computed by
kick_ros.hardware.launch_plan.hardware_nodes (tested without launch).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from kick_ros.hardware.launch_plan import hardware_nodes


def _nodes(context):
    share = get_package_share_directory("kick_ros")
    with open(os.path.join(share, "urdf", "kick_leg.urdf")) as fh:
        urdf = fh.read()
    specs = hardware_nodes(share, urdf=urdf,
                           driver=LaunchConfiguration("driver").perform(context),
                           plan_file=LaunchConfiguration("plan_file").perform(context),
                           case=LaunchConfiguration("case").perform(context),
                           preset=LaunchConfiguration("preset").perform(context))
    return [Node(package=s.package, executable=s.executable, name=s.name, output="screen",
                 parameters=s.parameters, arguments=s.arguments, remappings=s.remappings)
            for s in specs]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument("driver", default_value="ros2_control",
                              description="ros2_control (controller_manager) or motor_bridge"),
        DeclareLaunchArgument("plan_file", default_value="",
                              description="run this plan instead of optimising"),
        DeclareLaunchArgument("case", default_value="impact",
                              description="impact (Case 1) or push (Case 2)"),
        DeclareLaunchArgument("preset", default_value="quick",
                              description="optimiser preset (quick or paper)"),
        OpaqueFunction(function=_nodes),
    ])
