"""The ros2_control side, checked without ros2_control: the URDF parses with an
independent parser (urdf_parser_py) and its <ros2_control> block (ElementTree) has the
contract's interfaces; controllers.yaml names the contract's controllers, joints, frame
and topics; the hardware launch file's node list (computed by a plain function)."""
from __future__ import annotations

import ast
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from kick_ros.hardware.launch_plan import controller_names, hardware_nodes
from kick_ros.hardware.motors import load_motors

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "urdf" / "kick_leg.urdf"
CONTROLLERS = ROOT / "config" / "controllers.yaml"
EFFORT_JOINTS = ["ankle", "knee", "hip"]  # architecture.md: effort_controller's joints
STATE_JOINTS = ["ankle", "knee", "hip", "rail"]  # /joint_states names


def _block() -> ET.Element:
    blocks = ET.parse(URDF).getroot().findall("ros2_control")
    assert len(blocks) == 1
    return blocks[0]


def test_urdf_parses_with_an_independent_parser_and_has_limits():
    urdf_parser = pytest.importorskip("urdf_parser_py.urdf")
    robot = urdf_parser.URDF.from_xml_string(URDF.read_text())
    joints = {j.name: j for j in robot.joints}
    motors = load_motors(ROOT / "config" / "motors.yaml")
    monitor = yaml.safe_load((ROOT / "config" / "monitor.yaml").read_text())
    monitor_limits = monitor["monitor"]["ros__parameters"]["torque_limit_nm"]
    for i, name in enumerate(EFFORT_JOINTS):
        j = joints[name]
        assert j.type == "continuous" and j.limit is not None
        m = motors.motor(name)
        # one limit everywhere: URDF effort = bridge clamp = monitor limit
        assert j.limit.effort == m.torque_limit_nm == monitor_limits[i]
        assert j.limit.velocity == m.ranges.v_max / m.gear_ratio
    assert joints["rail"].type == "prismatic"


def test_ros2_control_block_has_the_contracts_interfaces():
    block = _block()
    assert block.get("type") == "system"
    assert block.find("hardware/plugin").text.strip()
    joints = {j.get("name"): j for j in block.findall("joint")}
    assert list(joints) == STATE_JOINTS
    for name, joint in joints.items():
        states = [s.get("name") for s in joint.findall("state_interface")]
        commands = [c.get("name") for c in joint.findall("command_interface")]
        assert states == ["position", "velocity", "effort"]
        assert commands == (["effort"] if name in EFFORT_JOINTS else [])  # rail: state only
    for name in EFFORT_JOINTS:
        cmd = joints[name].find("command_interface")
        limits = {p.get("name"): float(p.text) for p in cmd.findall("param")}
        assert limits == {"min": -10.0, "max": 10.0}
    sensors = block.findall("sensor")
    assert [s.get("name") for s in sensors] == ["toe_force"]
    assert [s.get("name") for s in sensors[0].findall("state_interface")] == \
        ["force.x", "force.y", "force.z"]
    assert {p.get("name"): p.text for p in sensors[0].findall("param")}["frame_id"] == "wall"


def test_controllers_match_the_wire_contract():
    from kick_ros.contract import EFFORT_COMMANDS, TOE_WRENCH

    doc = yaml.safe_load(CONTROLLERS.read_text())
    cm = doc["controller_manager"]["ros__parameters"]
    assert cm["update_rate"] == 1000
    assert cm["effort_controller"]["type"] == "effort_controllers/JointGroupEffortController"
    assert cm["joint_state_broadcaster"]["type"] == \
        "joint_state_broadcaster/JointStateBroadcaster"
    assert cm["toe_force"]["type"] == \
        "force_torque_sensor_broadcaster/ForceTorqueSensorBroadcaster"
    assert doc["effort_controller"]["ros__parameters"]["joints"] == EFFORT_JOINTS
    # a controller named N listens / publishes on /N/commands, /N/wrench
    assert EFFORT_COMMANDS.name == "/effort_controller/commands"
    assert TOE_WRENCH.name == "/toe_force/wrench"
    ft = doc["toe_force"]["ros__parameters"]
    assert ft["frame_id"] == "wall"
    declared = {f"toe_force/{s.get('name')}" for s in _block().find("sensor")
                .findall("state_interface")}
    assert set(ft["interface_names"]["force"].values()) <= declared
    assert controller_names(str(CONTROLLERS)) == ["joint_state_broadcaster", "effort_controller",
                                                  "toe_force"]


def test_launch_node_list_ros2_control():
    nodes = hardware_nodes(str(ROOT), urdf=URDF.read_text())
    names = [n.name for n in nodes]
    assert names == ["controller_manager", "spawner_joint_state_broadcaster",
                     "spawner_effort_controller", "spawner_toe_force", "robot_state_publisher",
                     "monitor", "optimizer"]
    cm = nodes[0]
    assert (cm.package, cm.executable) == ("controller_manager", "ros2_control_node")
    assert str(CONTROLLERS) in cm.parameters
    for spawner in nodes[1:4]:
        assert spawner.executable == "spawner"
        assert spawner.arguments[0] == spawner.name.removeprefix("spawner_")
    rsp = nodes[4]
    assert rsp.parameters[0]["robot_description"] == URDF.read_text()
    for node in nodes:  # the leg runs on the wall clock: nobody publishes /clock
        dicts = [p for p in node.parameters if isinstance(p, dict)]
        assert all(d.get("use_sim_time", False) is False for d in dicts)
    assert any(isinstance(p, str) and p.endswith("monitor.yaml") for p in nodes[5].parameters)
    _assert_monitor_sees_the_motors(nodes[5])
    # ros2_control's effort controller takes one command per period: streamed
    assert "execution" not in nodes[6].parameters[-1]
    assert "execute_lead_s" not in nodes[5].parameters[-1]


def _assert_monitor_sees_the_motors(monitor) -> None:
    """The monitor's take-off threshold is the leg's seen through config/motors.yaml's
    12-bit rates (M x 0.077 m/s), not the simulator's 1e-5 N s."""
    from kick_ros.hardware.motors import load_motors
    from kick_ros.hardware.resolution import takeoff_impulse_threshold_ns

    threshold = takeoff_impulse_threshold_ns(load_motors(ROOT / "config" / "motors.yaml"))
    assert monitor.name == "monitor" and threshold > 0.1
    assert monitor.parameters[-1]["takeoff_impulse_threshold_ns"] == threshold


def test_launch_node_list_motor_bridge():
    nodes = hardware_nodes(str(ROOT), urdf="<robot/>", driver="motor_bridge", plan_file="p.yaml")
    assert [n.name for n in nodes] == ["motor_bridge", "robot_state_publisher", "monitor",
                                       "optimizer"]
    assert nodes[0].parameters[0]["publish_robot_description"] is False
    assert nodes[-1].parameters[-1]["plan_file"] == "p.yaml"
    _assert_monitor_sees_the_motors(nodes[2])
    # the bridge executes the plan by its clock, as kick run --hardware runs it (timed)
    from kick_ros.hardware.launch_plan import EXECUTE_LEAD_S

    assert nodes[2].parameters[-1]["execute_lead_s"] == EXECUTE_LEAD_S > 0.0
    assert nodes[-1].parameters[-1]["execution"] == "timed"
    assert nodes[-1].parameters[-1]["stream_tail_s"] > EXECUTE_LEAD_S
    with pytest.raises(ValueError, match="driver"):
        hardware_nodes(str(ROOT), urdf="", driver="ethercat")


def test_launch_file_builds_its_nodes_from_the_tested_function():
    tree = ast.parse((ROOT / "launch" / "hardware.launch.py").read_text())
    imports = [n for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert any(n.module == "kick_ros.hardware.launch_plan" and
               [a.name for a in n.names] == ["hardware_nodes"] for n in imports)
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, "id", "") == "hardware_nodes"]
    assert len(calls) == 1
