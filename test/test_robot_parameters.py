"""The robot.* parameters of the nodes that simulate the leg (sim_node, optimizer): declared,
typed, read-only, described with their units, holding the leg in use, whether it comes
from config/robot.yaml as a params file (its empty lists arrive unset), robot_file or the
defaults; a robot_file that cannot be read is an error naming robot_file."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

import rclpy  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from kick_ros.core.errors import ParameterError  # noqa: E402
from kick_ros.core.params import RobotParams, load_params  # noqa: E402
from kick_ros.nodes.robot_params import ROBOT_PARAMETERS, robot_params_for  # noqa: E402

from conftest import domain_id  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ROBOT_YAML = ROOT / "config" / "robot.yaml"
DOMAIN_ID = domain_id("robot_parameters")


@pytest.fixture
def node_with():
    made: list[tuple[Node, rclpy.Context]] = []

    def make(args: list[str] | None = None, overrides: list[Parameter] | None = None) -> Node:
        context = rclpy.Context()
        rclpy.init(args=["test", *(args or [])], context=context, domain_id=DOMAIN_ID)
        node = Node("sim_node", context=context, parameter_overrides=overrides or [])
        made.append((node, context))
        return node

    yield make
    for node, context in made:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def _declared(node: Node) -> dict[str, object]:
    names = node.list_parameters(["robot"], 2).names
    return {n: node._parameters[n].value for n in names}


def test_robot_yaml_as_params_file_declares_every_field(node_with):
    node = node_with(["--ros-args", "--params-file", str(ROBOT_YAML)])
    overrides = node._parameter_overrides
    assert overrides["robot.com_offsets_m"].type_ == Parameter.Type.NOT_SET  # the empty list
    params = robot_params_for(node, "")
    assert params == load_params(ROBOT_YAML) == RobotParams()
    declared = _declared(node)
    assert set(declared) == {f"robot.{name}" for name, _, _ in ROBOT_PARAMETERS}
    assert declared["robot.lengths_m"] == list(params.lengths_m)
    assert declared["robot.friction_coefficient"] == params.friction_coefficient
    assert declared["robot.com_offsets_m"] is None                 # declared, no value: uniform
    for name, unit, _ in ROBOT_PARAMETERS:
        d = node.describe_parameter(f"robot.{name}")
        assert d.read_only and d.description and (f"[{unit}]" in d.description or not unit)
        array = isinstance(getattr(params, name), tuple)
        assert d.type == (Parameter.Type.DOUBLE_ARRAY if array else Parameter.Type.DOUBLE).value


def test_overrides_and_robot_file_give_the_values_in_use(node_with, tmp_path):
    node = node_with(overrides=[Parameter("robot.friction_coefficient", value=0.3)])
    assert robot_params_for(node, "").friction_coefficient == 0.3
    assert _declared(node)["robot.friction_coefficient"] == 0.3
    leg = tmp_path / "leg.yaml"
    leg.write_text("robot: {masses_kg: [0.5, 1.5, 1.5, 1.5], com_offsets_m: [0.03, 0.1, 0.1, "
                   "0.1]}\n")
    node = node_with()
    params = robot_params_for(node, str(leg))
    assert _declared(node)["robot.masses_kg"] == [0.5, 1.5, 1.5, 1.5] == list(params.masses_kg)
    assert _declared(node)["robot.com_offsets_m"] == [0.03, 0.1, 0.1, 0.1]


def test_a_missing_robot_file_names_the_parameter(node_with, tmp_path):
    with pytest.raises(ParameterError, match=r"^parameter robot_file: .*missing\.yaml"):
        robot_params_for(node_with(), str(tmp_path / "missing.yaml"))
