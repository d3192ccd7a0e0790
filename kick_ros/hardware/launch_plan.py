"""What ``launch/hardware.launch.py`` starts, as plain data (testable without launch).

Two ways to drive the leg, both on the wall clock (no ``use_sim_time``; nothing publishes
``/clock``):

* ``driver="ros2_control"``: ``controller_manager/ros2_control_node`` with
  ``config/controllers.yaml`` and the URDF's ``<ros2_control>`` block (its hardware plugin
  is the lab's), ``robot_state_publisher`` (TF and ``/robot_description``), one
  ``controller_manager/spawner`` per controller of ``controllers.yaml``;
* ``driver="motor_bridge"``: kick_ros's Python ``motor_bridge`` instead of the controller
  manager and the spawners, plus ``robot_state_publisher`` (TF and ``/robot_description``;
  the bridge's own ``/robot_description`` is switched off); the plan is executed by the
  bridge's clock (:func:`timed_execution`, as ``kick run --hardware``), not streamed.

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

__all__ = ["DRIVERS", "EXECUTE_LEAD_S", "NodeSpec", "controller_names", "hardware_nodes",
           "timed_execution"]

DRIVERS = ("ros2_control", "motor_bridge")
#: How long after ``/monitor/execute`` a timed plan starts on the node clock, s: its trip to
#: the motor bridge (a few ms) fits well inside, also on a loaded 2-core machine where the
#: emulated rig and the bridge's loop hold a core under SCHED_FIFO (seen: 273 ms; with 0.1 s
#: of lead the whole plan had passed when the bridge got it).
EXECUTE_LEAD_S = 0.5


def timed_execution() -> tuple[dict[str, Any], dict[str, Any]]:
    """The monitor's and the optimizer's parameters for a plan executed by the motor bridge's
    clock (``execution: timed``), as ``kick run --hardware`` and ``hardware.launch.py
    driver:=motor_bridge`` run it: the plan starts :data:`EXECUTE_LEAD_S` after the execute
    call; the optimizer follows the plan's time from its execute reply and disarms (zeros)
    after the plan's end and the lead."""
    return ({"hold_time_scale": 1.0, "execute_lead_s": EXECUTE_LEAD_S},
            {"execution": "timed", "stream_tail_s": EXECUTE_LEAD_S + 0.05})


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
    # the bridge executes a whole plan by its clock; ros2_control's effort controller takes
    # one command per period (streamed)
    monitor_timed, optimizer_timed = timed_execution() if driver == "motor_bridge" else ({}, {})
    nodes.append(NodeSpec("kick_ros", "monitor", "monitor",
                          parameters=[os.path.join(config, "monitor.yaml"),
                                      {**wall, **seen_through, **monitor_timed}]))
    nodes.append(NodeSpec("kick_ros", "optimizer", "optimizer",
                          parameters=[os.path.join(config, "robot.yaml"),
                                      os.path.join(config, "optimizer_node.yaml"),
                                      {**wall, "plan_file": plan_file, "case": case,
                                       "preset": preset, **optimizer_timed}]))
    return nodes
