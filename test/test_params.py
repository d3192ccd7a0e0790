"""Robot parameters: the config file and the typed defaults are the same numbers; bad
files give one error naming the field."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kick_ros.core.errors import ParameterError
from kick_ros.core.params import RobotParams, load_params

CONFIG = Path(__file__).resolve().parents[1] / "config" / "robot.yaml"


def test_config_file_equals_defaults():
    assert load_params(CONFIG) == RobotParams()


def test_paper_values_and_uniform_bars():
    p = RobotParams()
    np.testing.assert_allclose(p.l, [0.07, 0.30, 0.30, 0.20])
    np.testing.assert_allclose(p.m, [0.40, 1.58, 1.58, 1.42])
    np.testing.assert_allclose(p.s, p.l / 2)
    np.testing.assert_allclose(p.inertia, p.m * p.l ** 2 / 12)
    assert p.contact_stiffness_n_per_m == 1.7e7 and p.friction_coefficient == 0.1
    assert p.total_mass == pytest.approx(4.98)


@pytest.mark.parametrize("text, field", [
    ("robot: {lengths_m: [0.07, 0.3, 0.3]}", "robot.lengths_m"),
    ("robot: {masses_kg: [0.4, 1.58, -1.0, 1.42]}", "robot.masses_kg"),
    ("robot: {masses_kg: [0.4, 1.58, x, 1.42]}", "robot.masses_kg"),
    ("robot: {contact_stiffness_n_per_m: .nan}", "robot.contact_stiffness_n_per_m"),
    ("robot: {friction_coefficient: -0.1}", "robot.friction_coefficient"),
    ("robot: {friction_coefficent: 0.1}", "robot.friction_coefficent"),
    ("robot: {com_offsets_m: [0.1, 0.1, 0.1, 0.1]}", "robot.com_offsets_m"),
    ("/**:\n  ros__parameters:\n    robot:\n      masses_kg: 3\n", "robot.masses_kg"),
    ("[1, 2]", "top level"),
    ("robot: {lengths_m: [0.07, 0.3\n", "not valid YAML"),
])
def test_bad_parameter_files_name_the_field(tmp_path, text, field):
    f = tmp_path / "p.yaml"
    f.write_text(text)
    with pytest.raises(ParameterError) as e:
        load_params(f)
    msg = str(e.value)
    assert field in msg and "\n" not in msg


def test_missing_file(tmp_path):
    with pytest.raises(ParameterError, match="cannot read"):
        load_params(tmp_path / "nope.yaml")


def test_ros_parameter_file_with_any_node_name(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("sim_node:\n  ros__parameters:\n    robot:\n      friction_coefficient: 0.3\n")
    assert load_params(f).friction_coefficient == 0.3
