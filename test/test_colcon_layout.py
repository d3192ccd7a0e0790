"""`colcon build` of the package gives the layout `ros2 run` relies on.

ros2 run finds a package's prefix through the ament index (a marker file
share/ament_index/resource_index/packages/<pkg> under a prefix of AMENT_PREFIX_PATH),
then runs the executable file of that exact name under <prefix>/lib/<pkg>. This test
builds a copy of the tracked sources with colcon into a temporary folder and finds every
console script that way, with ament_index_python, as ros2 run does.
"""
from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
COLCON = Path(sys.executable).with_name("colcon")
#: The executables of the architecture (shared/design/architecture.md).
NODE_EXECUTABLES = {"sim_node", "optimizer", "monitor", "playback", "bringup", "recorder"}


def _console_scripts() -> list[str]:
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == "console_scripts":
                    return [ast.literal_eval(e).split("=")[0].strip() for e in value.elts]
    raise AssertionError("setup.py declares no console_scripts")


def _copy_sources(dest: Path) -> None:
    try:
        files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                               cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        shutil.copytree(ROOT, dest, ignore=shutil.ignore_patterns(".venv", "build", "install",
                                                                  "log", ".git", "__pycache__"))
        return
    for rel in files:
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)


@pytest.fixture(scope="module")
def install(tmp_path_factory) -> Path:
    if not COLCON.exists():
        pytest.fail(f"colcon not installed next to {sys.executable} (scripts/setup installs it)")
    top = tmp_path_factory.mktemp("colcon")
    src = top / "src" / "kick_ros"
    src.mkdir(parents=True)
    _copy_sources(src)
    proc = subprocess.run([str(COLCON), "--log-base", str(top / "log"), "build",
                           "--base-paths", str(top / "src"), "--build-base", str(top / "build"),
                           "--install-base", str(top / "install")],
                          cwd=top, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return top / "install"


def test_ament_index_marker_and_package_xml(install):
    prefix = install / "kick_ros"
    assert (prefix / "share/ament_index/resource_index/packages/kick_ros").is_file()
    assert (prefix / "share/kick_ros/package.xml").is_file()
    assert (prefix / "share/kick_ros/config/robot.yaml").is_file()


def test_every_executable_is_found_the_way_ros2_run_finds_it(install):
    declared = _console_scripts()
    assert "kick" in declared
    env = dict(os.environ, AMENT_PREFIX_PATH=str(install / "kick_ros"))
    code = (
        "import os, sys\n"
        "from ament_index_python.packages import get_package_prefix\n"
        "prefix = get_package_prefix('kick_ros')\n"
        "for name in sys.argv[1:]:\n"
        "    path = os.path.join(prefix, 'lib', 'kick_ros', name)\n"
        "    assert os.path.isfile(path) and os.access(path, os.X_OK), path\n"
        "print(prefix)\n")
    proc = subprocess.run([sys.executable, "-c", code, *declared], env=env, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert Path(proc.stdout.strip()) == install / "kick_ros"


def test_node_executables_are_declared():
    assert NODE_EXECUTABLES <= set(_console_scripts())


def test_installed_kick_command_runs_from_the_install_tree(install):
    site = next((install / "kick_ros" / "lib").glob("python3*/site-packages"))
    env = dict(os.environ, PYTHONPATH=str(site))
    exe = install / "kick_ros" / "lib" / "kick_ros" / "kick"
    proc = subprocess.run([str(exe), "simulate", "--json"], env=env, capture_output=True,
                          text=True, timeout=300, cwd=install)
    assert proc.returncode == 0, proc.stderr
    assert '"takeoff":true' in proc.stdout
    # the code that ran is the installed copy, not the source tree
    check = subprocess.run([sys.executable, "-c", "import kick_ros; print(kick_ros.__file__)"],
                           env=env, capture_output=True, text=True, cwd=install)
    assert str(site) in check.stdout
