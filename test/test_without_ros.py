"""The core without ROS: with rclpy, the ROS message packages, the bag readers and
matplotlib made unimportable, ``kick`` still simulates and optimises, and the verbs that need
the missing parts say so in one line (exit 2) before writing anything."""
from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: What the core and the safety logic must never import.
ROS = ("rclpy", "rosidl_runtime_py", "rosidl_parser", "rclpy_message_converter",
       "std_msgs", "sensor_msgs", "geometry_msgs", "trajectory_msgs", "diagnostic_msgs",
       "std_srvs", "rosgraph_msgs", "visualization_msgs", "builtin_interfaces",
       "lifecycle_msgs", "rosbags")
#: Made unimportable for the CLI runs: ROS, and the optional bag and plot packages.
BLOCKED = ROS + ("mcap", "mcap_ros2", "matplotlib")

SITECUSTOMIZE = f'''
import sys
class _Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {BLOCKED!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None
sys.meta_path.insert(0, _Block())
'''


@pytest.fixture(scope="module")
def kick(tmp_path_factory):
    site = tmp_path_factory.mktemp("noros")
    (site / "sitecustomize.py").write_text(SITECUSTOMIZE)
    env = dict(os.environ, PYTHONPATH=str(site))

    def run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "kick_ros.cli.main", *args], cwd=cwd,
                              env=env, capture_output=True, text=True, timeout=300)
    run.env = env
    return run


def test_the_blocker_blocks(kick, tmp_path):
    """rclpy is installed, and unimportable under the blocker: the tests below mean something."""
    probe = "import rclpy"
    assert subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0
    blocked = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                             env=kick.env)
    assert blocked.returncode != 0 and "No module named 'rclpy'" in blocked.stderr


def test_simulate_and_optimize_work_without_ros(kick, tmp_path):
    r = kick("simulate", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["takeoff"] and doc["takeoff_velocity"] > 0
    r = kick("optimize", "--case", "impact", "--preset", "quick", "--seed", "1",
             "--set", "generations=3", "--out", str(tmp_path / "opt"), "--progress", "none",
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "opt" / "plan.yaml").exists()


def test_run_without_ros_is_one_line_and_writes_nothing(kick, tmp_path):
    r = kick("run", "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "rclpy" in lines[0] and "kick_ros[ros" in lines[0], r.stderr
    assert not (tmp_path / "run").exists()


def test_plot_without_matplotlib_is_one_line(kick, tmp_path):
    r = kick("plot", str(ROOT / "kick_ros" / "data" / "default_plan.yaml"),
             "--out", str(tmp_path / "fig"), cwd=tmp_path)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "matplotlib" in r.stderr


@pytest.mark.parametrize("package", ["core", "safety"])
def test_no_module_of_the_core_imports_ros(package):
    for path in sorted((ROOT / "kick_ros" / package).glob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                assert name.split(".")[0] not in ROS, f"{path.name} imports {name}"
