"""What ``launch/hardware.launch.py`` starts, as plain data (testable without launch).

Two ways to drive the leg, both on the wall clock (no ``use_sim_time``; nothing publishes
``/clock``):

* ``driver="ros2_control"``: ``controller_manager/ros2_control_node`` with
  ``config/controllers.yaml`` and the URDF's ``<ros2_control>`` block (its hardware plugin
  is the lab's), ``robot_state_publisher`` (TF and ``/robot_description``), one
  ``controller_manager/spawner`` per controller of ``controllers.yaml``;
* ``driver="motor_bridge"``: kick_ros's Python ``motor_bridge`` instead of the controller
  manager and the spawners, plus ``robot_state_publisher`` (TF and ``/robot_description``;
  the bridge's own ``/robot_description`` is switched off).

Both start the monitor (``config/monitor.yaml``, and the take-off threshold of a leg seen
through the motors of ``config/motors.yaml``: :func:`kick_ros.hardware.resolution.monitor_parameters`;
a ros2_control plugin reports the same motors) and the optimizer (``config/robot.yaml``,
``config/optimizer_node.yaml``).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import yaml

from ..contract import ROBOT_DESCRIPTION

__all__ = ["DRIVERS", "NodeSpec", "controller_names", "hardware_nodes"]

DRIVERS = ("ros2_control", "motor_bridge")


@dataclass(frozen=True)
class NodeSpec:
    """One node of the launch: what ``launch_ros.actions.Node`` takes."""

    package: str
    executable: str
    name: str
    parameters: list[Any] = field(default_factory=list)
    arguments: list[str] = field(default_factory=list)
    remappings: list[tuple[str, str]] = field(default_factory=list)


def controller_names(controllers_file: str) -> list[str]:
    """The controllers ``controllers.yaml`` declares under ``controller_manager``."""
    with open(controllers_file) as fh:
        doc = yaml.safe_load(fh)
    params = doc["controller_manager"]["ros__parameters"]
    return [name for name, value in params.items() if isinstance(value, dict) and "type" in value]


def hardware_nodes(share: str, *, urdf: str, driver: str = "ros2_control",
                   plan_file: str = "", case: str = "impact", preset: str = "quick"
                   ) -> list[NodeSpec]:
    """The nodes of ``hardware.launch.py`` (see the module docstring).

    Args:
        share: the package's share folder (``config/`` is under it).
        urdf: the URDF text (robot_state_publisher's ``robot_description``).
        driver: ``ros2_control`` or ``motor_bridge``.
        plan_file, case, preset: the optimizer's.
    """
    if driver not in DRIVERS:
        raise ValueError(f"driver: expected one of {', '.join(DRIVERS)}, got {driver!r}")
    config = os.path.join(share, "config")
    wall = {"use_sim_time": False}
    nodes: list[NodeSpec] = []
    if driver == "ros2_control":
        controllers = os.path.join(config, "controllers.yaml")
        nodes.append(NodeSpec("controller_manager", "ros2_control_node", "controller_manager",
                              parameters=[controllers, wall],
                              remappings=[("~/robot_description", ROBOT_DESCRIPTION.name)]))
        for name in controller_names(controllers):
            nodes.append(NodeSpec("controller_manager", "spawner", f"spawner_{name}",
                                  arguments=[name, "--controller-manager",
                                             "/controller_manager"]))
        nodes.append(NodeSpec("robot_state_publisher", "robot_state_publisher",
                              "robot_state_publisher",
                              parameters=[{"robot_description": urdf, **wall}]))
    else:
        nodes.append(NodeSpec("kick_ros", "motor_bridge", "motor_bridge",
                              parameters=[{"motors_file": os.path.join(config, "motors.yaml"),
                                           "publish_robot_description": False, **wall}]))
        nodes.append(NodeSpec("robot_state_publisher", "robot_state_publisher",
                              "robot_state_publisher",
                              parameters=[{"robot_description": urdf, **wall}]))
    from .motors import load_motors
    from .resolution import monitor_parameters

    seen_through = monitor_parameters(load_motors(os.path.join(config, "motors.yaml")))
    nodes.append(NodeSpec("kick_ros", "monitor", "monitor",
                          parameters=[os.path.join(config, "monitor.yaml"),
                                      {**wall, **seen_through}]))
    nodes.append(NodeSpec("kick_ros", "optimizer", "optimizer",
                          parameters=[os.path.join(config, "robot.yaml"),
                                      os.path.join(config, "optimizer_node.yaml"),
                                      {**wall, "plan_file": plan_file, "case": case,
                                       "preset": preset}]))
    return nodes
