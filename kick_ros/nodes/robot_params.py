"""The leg a node simulates: from ``robot.*`` parameters, a robot file, or the defaults.

config/robot.yaml is a ``/**: ros__parameters: robot: {...}`` file, so passing it as
``--params-file`` gives every node ``robot.lengths_m``, ``robot.masses_kg``... overrides;
``robot_file`` names the same YAML instead. :func:`robot_params_for` builds the leg from
whichever is given and then declares every ``robot.*`` parameter (typed, read-only, with a
description and unit) with the values of the leg in use, so that ``ros2 param list`` /
``describe`` / ``get`` show the leg the node simulates. ROS has no typed empty list:
the file's empty ``com_offsets_m: []`` / ``inertias_kg_m2: []`` arrive unset, mean
"uniform bars" as in the file, and are declared as double arrays with no value.
"""
from __future__ import annotations

from typing import Any

from ..core.errors import ParameterError
from ..core.params import RobotParams, load_params, params_from_mapping

__all__ = ["ROBOT_PARAMETERS", "ROBOT_PREFIX", "declare_robot_parameters", "robot_params_for"]

#: Prefix of the robot parameters in a params file.
ROBOT_PREFIX = "robot."
#: ``(field of RobotParams, unit, description)`` of each ``robot.*`` parameter.
ROBOT_PARAMETERS: tuple[tuple[str, str, str], ...] = (
    ("lengths_m", "m", "link lengths l_1..l_4: foot, lower leg, thigh, torso"),
    ("masses_kg", "kg", "link masses m_1..m_4"),
    ("com_offsets_m", "m", "distance s_i from O_i to each link's centre of gravity; unset "
     "(an empty list in the file) = uniform bars, s_i = l_i / 2"),
    ("inertias_kg_m2", "kg m^2", "moment of inertia I_i of each link about its centre of "
     "gravity; unset (an empty list in the file) = uniform bars, I_i = m_i l_i^2 / 12"),
    ("contact_stiffness_n_per_m", "N/m", "stiffness K of the wall's Hooke law"),
    ("friction_coefficient", "", "Coulomb friction coefficient mu of the toe on the wall"),
)


def robot_params_for(node: Any, robot_file: str) -> RobotParams:
    """The node's leg: its ``robot.*`` parameter overrides, else ``robot_file`` (a YAML in
    the config/robot.yaml format), else the paper's defaults; then the ``robot.*``
    parameters are declared (:func:`declare_robot_parameters`). Raises ParameterError
    naming the parameter when a value is bad, the file cannot be read, or both ways are
    used."""
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    block = {name[len(ROBOT_PREFIX):]: (() if p.value is None else p.value)
             for name, p in overrides.items() if name.startswith(ROBOT_PREFIX)}
    if block and robot_file:
        raise ParameterError(f"parameters {ROBOT_PREFIX}* and robot_file: give one of them "
                             f"(robot_file = {robot_file!r})")
    if block:
        params = params_from_mapping(block)
    else:
        try:
            params = load_params(robot_file or None)
        except ParameterError as exc:
            raise ParameterError(f"parameter robot_file: {exc}") from None
    declare_robot_parameters(node, params)
    return params


def declare_robot_parameters(node: Any, params: RobotParams) -> None:
    """Declare ``robot.<field>`` on ``node`` for every field of ``params`` (read-only, the
    value in use; an empty list as a double array without a value). Parameters already
    declared (a second configure) are left as they are."""
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.parameter import Parameter

    for name, unit, text in ROBOT_PARAMETERS:
        full = ROBOT_PREFIX + name
        if node.has_parameter(full):
            continue
        value = getattr(params, name)
        descriptor = ParameterDescriptor(
            description=text + (f" [{unit}]" if unit else ""), read_only=True,
            additional_constraints="from robot.* overrides, robot_file, or the paper's leg")
        if isinstance(value, tuple):
            node.declare_parameter(full, [float(v) for v in value] if value
                                   else Parameter.Type.DOUBLE_ARRAY, descriptor,
                                   ignore_override=True)
        else:
            node.declare_parameter(full, float(value), descriptor, ignore_override=True)
