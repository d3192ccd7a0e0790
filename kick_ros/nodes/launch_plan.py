"""What ``launch/kick.launch.py`` starts, as plain data: each node's executable, parameter
files and overrides, and the exact ``--ros-args`` launch_ros hands to it.

``ros2 launch kick_ros kick.launch.py [preset:=quick] [case:=impact] [plan_file:=PATH]
[real_time_factor:=0.0] [use_rsp:=false]`` calls :func:`kick_launch` with the arguments'
values and turns each :class:`NodeLaunch` into a ``launch_ros.actions.Node``; the tests call
:meth:`NodeLaunch.ros_arguments`, which builds the command line as launch_ros (Jazzy,
``launch_ros/actions/node.py``) does, and start the real executables with it.

Precedence, as rcl and rclpy apply it: parameters are grouped by the node name they are
given for (``/**`` or the node's own), the groups applied in the order in which their name
first appears on the command line, later files overriding earlier ones within a group. A
``/**`` file first (robot.yaml) therefore ranks below the node's own block, and so would
launch_ros's file for a dict of overrides, which it writes under ``/**`` unless the node's
name *and* namespace are given. Every node here has both (namespace ``/``), so its overrides
file is written under ``/<name>``: the same group as the node's own YAML block, and last.
"""
from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml

from ..contract import MONITOR_NODE, OPTIMIZER_NODE, SIM_NODE
from ..core.errors import KickError

__all__ = ["LAUNCH_ARGUMENTS", "LaunchArgument", "LaunchArgumentError", "NodeLaunch", "cmdline",
           "kick_launch"]

PACKAGE = "kick_ros"


class LaunchArgumentError(KickError, ValueError):
    """A launch argument's value cannot be used (the message names the argument)."""


@dataclass(frozen=True)
class LaunchArgument:
    """One ``name:=value`` argument of kick.launch.py."""

    name: str
    default: str
    description: str


#: The launch file's arguments, in the order it declares them.
LAUNCH_ARGUMENTS: tuple[LaunchArgument, ...] = (
    LaunchArgument("preset", "quick", "optimiser preset (quick or paper): the optimizer's "
                   "preset parameter"),
    LaunchArgument("case", "impact", "impact (Case 1) or push (Case 2): the optimizer's case "
                   "parameter"),
    LaunchArgument("plan_file", "", "run this plan instead of optimising: the optimizer's "
                   "plan_file parameter"),
    LaunchArgument("real_time_factor", "0.0", "sim_node's real_time_factor (0 = lockstep: "
                   "every control period waits for its command)"),
    LaunchArgument("use_rsp", "false", "also start robot_state_publisher with the URDF"),
)


@dataclass(frozen=True)
class NodeLaunch:
    """One node of the launch: what launch_ros's ``Node`` action is given.

    Attributes:
        package: ROS package of the executable.
        executable: executable name (``ros2 run <package> <executable>``).
        name: node name (``-r __node:=``).
        namespace: node namespace (``-r __ns:=``); ``/`` so that the name is fully
            specified and the overrides file is keyed by it.
        parameters: parameter files (paths) and dicts of overrides, in order.
    """

    package: str
    executable: str
    name: str
    namespace: str = "/"
    parameters: tuple[str | Mapping[str, Any], ...] = field(default_factory=tuple)

    @property
    def fully_qualified_name(self) -> str:
        """``/<namespace>/<name>``, as launch_ros names the node."""
        return self.namespace.rstrip("/") + "/" + self.name

    def ros_arguments(self, *, params_dir: str | os.PathLike[str] | None = None) -> list[str]:
        """The arguments launch_ros passes after the executable: ``--ros-args``, the name
        and namespace remaps, then ``--params-file`` per file and per dict (a dict goes to
        a new YAML file in ``params_dir`` -- default the temp dir, as launch_ros does -- under
        the node's full name)."""
        args = ["--ros-args", "-r", f"__node:={self.name}"]
        if self.namespace:
            args += ["-r", f"__ns:={self.namespace}"]
        for entry in self.parameters:
            if isinstance(entry, Mapping):
                args += ["--params-file", self._write_overrides(entry, params_dir)]
            else:
                args += ["--params-file", os.path.abspath(entry)]
        return args

    def _write_overrides(self, params: Mapping[str, Any],
                         params_dir: str | os.PathLike[str] | None) -> str:
        with tempfile.NamedTemporaryFile("w", prefix="launch_params_", suffix="",
                                         dir=params_dir, delete=False) as fh:
            yaml.dump({self.fully_qualified_name: {"ros__parameters": dict(params)}}, fh,
                      default_flow_style=False)
            return fh.name


def kick_launch(share: str | os.PathLike[str], *, preset: str = "quick", case: str = "impact",
                plan_file: str = "", real_time_factor: float | str = 0.0,
                use_rsp: bool | str = False) -> list[NodeLaunch]:
    """The nodes of kick.launch.py for these argument values (strings as launch gives
    them, or typed values), monitor first.

    Args:
        share: the package's share directory (``config/`` and ``urdf/`` in it).
        preset, case, plan_file: the optimizer's parameters of those names.
        real_time_factor: sim_node's ``real_time_factor`` (a number).
        use_rsp: also start ``robot_state_publisher`` (true/false).

    Raises:
        LaunchArgumentError: a value that is not of the argument's type.
    """
    config = Path(share) / "config"
    rtf = _number("real_time_factor", real_time_factor)
    nodes = [
        NodeLaunch(PACKAGE, "monitor", MONITOR_NODE,
                   parameters=(str(config / "monitor.yaml"), {"use_sim_time": True})),
        NodeLaunch(PACKAGE, "sim_node", SIM_NODE,
                   parameters=(str(config / "robot.yaml"), str(config / "sim_node.yaml"),
                               {"real_time_factor": rtf})),
        NodeLaunch(PACKAGE, "optimizer", OPTIMIZER_NODE,
                   parameters=(str(config / "robot.yaml"), str(config / "optimizer_node.yaml"),
                               {"use_sim_time": True, "preset": str(preset), "case": str(case),
                                "plan_file": str(plan_file)})),
    ]
    if _flag("use_rsp", use_rsp):
        urdf = (Path(share) / "urdf" / "kick_leg.urdf").read_text()
        nodes.append(NodeLaunch("robot_state_publisher", "robot_state_publisher",
                                "robot_state_publisher",
                                parameters=({"robot_description": urdf, "use_sim_time": True},)))
    return nodes


def _number(name: str, value: float | str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise LaunchArgumentError(f"launch argument {name}: expected a number, "
                                  f"got {value!r}") from None
    return number


def _flag(name: str, value: bool | str) -> bool:
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in ("true", "1", "yes"):
        return True
    if text in ("false", "0", "no", ""):
        return False
    raise LaunchArgumentError(f"launch argument {name}: expected true or false, got {value!r}")


def cmdline(node: NodeLaunch, executable_path: str | os.PathLike[str], *,
            params_dir: str | os.PathLike[str] | None = None) -> Sequence[str]:
    """``[executable_path, *node.ros_arguments()]``: the process launch_ros starts."""
    return [str(executable_path), *node.ros_arguments(params_dir=params_dir)]
