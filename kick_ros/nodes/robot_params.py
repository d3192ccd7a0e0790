"""The leg a node simulates: from ``robot.*`` parameters, a robot file, or the defaults.

config/robot.yaml is a ``/**: ros__parameters: robot: {...}`` file, so passing it as
``--params-file`` gives every node ``robot.lengths_m``, ``robot.masses_kg``... overrides
(its empty lists arrive as unset values, which mean "uniform bar" as in the file). The
simulator and the optimiser read them here rather than declaring them (an empty list
cannot be a typed ROS parameter); ``robot_file`` names the same YAML instead.
"""
from __future__ import annotations

from typing import Any

from ..core.errors import ParameterError
from ..core.params import RobotParams, load_params, params_from_mapping

__all__ = ["ROBOT_PREFIX", "robot_params_for"]

#: Prefix of the robot parameters in a params file.
ROBOT_PREFIX = "robot."


def robot_params_for(node: Any, robot_file: str) -> RobotParams:
    """The node's leg: its ``robot.*`` parameter overrides, else ``robot_file`` (a YAML in
    the config/robot.yaml format), else the paper's defaults. Raises ParameterError naming
    the parameter when a value is bad, or when both ways are used."""
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    block = {name[len(ROBOT_PREFIX):]: (() if p.value is None else p.value)
             for name, p in overrides.items() if name.startswith(ROBOT_PREFIX)}
    if block and robot_file:
        raise ParameterError(f"parameters {ROBOT_PREFIX}* and robot_file: give one of them "
                             f"(robot_file = {robot_file!r})")
    if block:
        return params_from_mapping(block)
    return load_params(robot_file or None)
