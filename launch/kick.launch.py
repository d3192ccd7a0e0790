"""A simulated kick: sim_node, optimizer and monitor, with their parameter files.

    ros2 launch kick_ros kick.launch.py [preset:=quick] [case:=impact] [plan_file:=PATH]
        [real_time_factor:=0.0] [use_rsp:=false]

The monitor and the optimiser run on sim time (sim_node publishes /clock). Parameters come
from share/kick_ros/config/{sim_node,optimizer_node,monitor}.yaml (and robot.yaml for the
simulator and the optimiser: the leg); each argument above overrides its node's parameter
of that name (``kick_ros.nodes.launch_plan``, where the nodes, their files and the
precedence are, as plain data the tests start the executables from). With use_rsp:=true a
robot_state_publisher publishes the leg's TF from /joint_states and urdf/kick_leg.urdf
(needs the robot_state_publisher package).
For users without launch: ``ros2 run kick_ros bringup`` starts the same three nodes in one
process, and ``kick run`` executes and records one kick.
"""
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from kick_ros.nodes.launch_plan import LAUNCH_ARGUMENTS, kick_launch


def _nodes(context, *args, **kwargs):
    values = {a.name: LaunchConfiguration(a.name).perform(context) for a in LAUNCH_ARGUMENTS}
    return [Node(package=n.package, executable=n.executable, name=n.name,
                 namespace=n.namespace, output="screen", parameters=list(n.parameters))
            for n in kick_launch(get_package_share_directory("kick_ros"), **values)]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        *(DeclareLaunchArgument(a.name, default_value=a.default, description=a.description)
          for a in LAUNCH_ARGUMENTS),
        OpaqueFunction(function=_nodes),
    ])
