"""`kick simulate`: the JSON result, and one line naming the field on every bad input."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from kick_ros.cli.main import main
from kick_ros.cli.simulate import default_plan_path
from kick_ros.core.plan import load_plan
from kick_ros.core.simulate import simulate

GOOD = "t_f: 0.08\nphi0: [1.2, -0.6, 0.6]\na:\n  - [1.6, 0.3, 0.3]\n  - [0.0, 0.0, 0.0]\n"


def _write(tmp_path, text, name="plan.yaml"):
    f = tmp_path / name
    f.write_text(text)
    return f


def test_json_result_has_the_contract_fields(tmp_path, capsys):
    f = _write(tmp_path, GOOD)
    assert main(["simulate", str(f), "--json"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1
    doc = json.loads(out[0])
    for key in ("takeoff", "takeoff_time", "takeoff_velocity", "contact_start",
                "peak_normal_force", "G_y_at_0_2", "J"):
        assert key in doc
    ref = simulate(load_plan(f))
    assert doc["takeoff"] is True
    assert doc["takeoff_velocity"] == ref.takeoff_velocity
    assert doc["J"] == pytest.approx(0.5 * 0.08 * (1.6 ** 2 + 0.3 ** 2 * 2))


def test_no_takeoff_gives_nulls(tmp_path, capsys):
    f = _write(tmp_path, GOOD)
    assert main(["simulate", str(f), "--json", "--horizon", "0.01"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["takeoff"] is False and doc["takeoff_velocity"] is None and doc["takeoff_time"] is None


def test_json_plan_and_default_plan(tmp_path, capsys):
    f = _write(tmp_path, json.dumps({"t_f": 0.08, "phi0": [1.2, -0.6, 0.6], "a": [[1.6, 0.3, 0.3]]}),
               name="plan.json")
    assert main(["simulate", str(f), "--json"]) == 0
    capsys.readouterr()
    assert main(["simulate"]) == 0
    assert "take-off" in capsys.readouterr().out
    assert default_plan_path().is_file()


@pytest.mark.parametrize("text, field", [
    ("phi0: [1.2, -0.6, 0.6]\na: [[1, 0, 0]]\n", "t_f"),
    ("t_f: 0.08\na: [[1, 0, 0]]\n", "phi0"),
    ("t_f: 0.08\nphi0: [1.2, -0.6, 0.6]\n", "a"),
    ("t_f: 0\nphi0: [1.2, -0.6, 0.6]\na: [[1, 0, 0]]\n", "t_f"),
    ("t_f: -0.1\nphi0: [1.2, -0.6, 0.6]\na: [[1, 0, 0]]\n", "t_f"),
    ("t_f: .nan\nphi0: [1.2, -0.6, 0.6]\na: [[1, 0, 0]]\n", "t_f"),
    ("t_f: 0.08\nphi0: [1.2, -0.6]\na: [[1, 0, 0]]\n", "phi0"),
    ("t_f: 0.08\nphi0: [1.2, -0.6, .inf]\na: [[1, 0, 0]]\n", "phi0[2]"),
    ("t_f: 0.08\nphi0: [1.7, -0.6, 0.6]\na: [[1, 0, 0]]\n", "phi0[0]"),
    ("t_f: 0.08\nphi0: [1.2, 0.1, 0.6]\na: [[1, 0, 0]]\n", "phi0[1]"),
    ("t_f: 0.08\nphi0: [1.2, -0.6, -0.1]\na: [[1, 0, 0]]\n", "phi0[2]"),
    ("t_f: 0.08\nphi0: [1.2, -0.6, 0.6]\na: [[1, 0]]\n", "a[0]"),
    ("t_f: 0.08\nphi0: [1.2, -0.6, 0.6]\na: [[1, 0, 0], [0, nope, 0]]\n", "a[1][1]"),
    ("t_f: 0.08\nphi0: [1.2, -0.6, 0.6]\na: []\n", "a"),
    ("t_f: 0.08\nphi0: [1.2, -0.6, 0.6]\na: 3\n", "a"),
    ("t_f: yes\nphi0: [1.2, -0.6, 0.6]\na: [[1, 0, 0]]\n", "t_f"),
    ("- 1\n- 2\n", "plan"),
    ("t_f: [0.08\n", "not valid YAML"),
])
def test_bad_plans_give_one_line_naming_the_field(tmp_path, capsys, text, field):
    f = _write(tmp_path, text)
    assert main(["simulate", str(f), "--json"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and field in err and "Traceback" not in err


def test_unknown_parameter_and_bad_horizon(tmp_path, capsys):
    f = _write(tmp_path, GOOD)
    p = _write(tmp_path, "robot:\n  stiffness: 1.0\n", name="params.yaml")
    assert main(["simulate", str(f), "--params", str(p)]) == 2
    err = capsys.readouterr().err
    assert "robot.stiffness" in err and err.count("\n") == 1
    with pytest.raises(SystemExit) as e:
        main(["simulate", str(f), "--horizon", "-1"])
    assert e.value.code == 2
    assert "--horizon" in capsys.readouterr().err
    assert main(["simulate", str(tmp_path / "missing.yaml")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_installed_command_exits_2_without_traceback(tmp_path):
    f = _write(tmp_path, "t_f: 0.08\nphi0: [1.2, -0.6, 0.6]\n")
    proc = subprocess.run([sys.executable, "-m", "kick_ros.cli.main", "simulate", str(f)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "kick simulate: error: a: missing (a plan needs t_f, phi0, a)"
