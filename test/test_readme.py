"""The README says what the code does: every node parameter is in its node's "ROS 2
interface" table with its unit, the opening commands are the ones CI and users run, and
every file the README names exists (its topics and services: test/test_contract.py)."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def readme_section(title: str) -> str:
    """The README's ``### title`` section, up to the next heading of level 2 or 3."""
    start = README.index(f"\n### {title}\n")
    match = re.compile(r"\n#{2,3} ").search(README, start + 1)
    return README[start:match.start() if match else None]


def _params(node: str):
    pytest.importorskip("rclpy")
    module = {"sim_node": "sim_node", "optimizer": "optimizer_node",
              "monitor": "monitor_node", "playback": "playback_node",
              "recorder": "recorder_node", "motor_bridge": "motor_bridge"}[node]
    return __import__(f"kick_ros.nodes.{module}", fromlist=["PARAMS"]).PARAMS


@pytest.mark.parametrize("node", ["sim_node", "optimizer", "monitor", "playback", "recorder",
                                  "motor_bridge"])
def test_every_parameter_is_documented_with_its_unit(node):
    section = readme_section(node)
    assert "#### Parameters" in section
    for p in _params(node):
        row = re.search(rf"^\| `{re.escape(p.name)}` \|([^\n]*)$", section, re.MULTILINE)
        assert row, f"{node}: parameter {p.name} missing from the README"
        cells = [c.strip() for c in row.group(1).split("|")]
        assert cells[2] == (p.unit or "-"), f"{node}.{p.name}: unit {cells[2]!r} != {p.unit!r}"


def test_the_opening_commands_are_what_ci_and_users_run():
    block = README[README.index("```bash"):]
    block = block[:block.index("```", 3)]
    commands = [line.split("#")[0].strip() for line in block.splitlines()[1:] if line.strip()]
    assert commands == ["./scripts/setup && .venv/bin/kick run", "./scripts/test"]
    assert "./scripts/test" in (ROOT / ".ci" / "run").read_text()


def test_every_named_file_exists():
    named = set(re.findall(r"`?((?:bench|results|docs|config|test|kick_ros|scripts)/[\w./-]+"
                           r"\.(?:py|sh|yaml|md|csv|png|json))", README))
    assert named, "the README names files"
    missing = sorted(n for n in named if not (ROOT / n).exists())
    assert not missing, missing


def test_the_robot_parameters_are_documented_with_their_units():
    pytest.importorskip("rclpy")
    from kick_ros.nodes.robot_params import ROBOT_PARAMETERS

    for name, unit, _text in ROBOT_PARAMETERS:
        row = re.search(rf"^\| `robot\.{name}` \|([^\n]*)$", README, re.MULTILINE)
        assert row, f"robot.{name} missing from the README"
        assert [c.strip() for c in row.group(1).split("|")][2] == (unit or "-"), name
