"""package.xml names what the code imports, by keys rosdep resolves: every import of a
third-party or ROS package in kick_ros/ and launch/ has its exec_depend (a few optional
extras excepted, each with its reason), and every Python key is one of ros/rosdistro's
rosdep/python.yaml keys (checked there on 2026-12-17)."""
from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: import name -> rosdep key (ROS packages are their own keys).
PYTHON_KEYS = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
               "tqdm": "python3-tqdm", "numba": "python3-numba",
               "matplotlib": "python3-matplotlib", "rosbags": "python3-rosbags-pip",
               "mcap": "mcap-ros2-support", "can": "python3-can"}
#: Imports with no exec_depend, and why.
OPTIONAL = {"distributed": "dask has no rosdep key: the dist extra",
            "cma": "benches only (CMA-ES baseline): the opt extra",
            "lz4": "reading lz4-compressed bags made elsewhere; no rosdep key",
            "zstandard": "reading zstd-compressed bags made elsewhere; no rosdep key"}


def _imports() -> set[str]:
    found = set()
    for path in [*(ROOT / "kick_ros").rglob("*.py"), *(ROOT / "launch").rglob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
    return {m for m in found if m not in sys.stdlib_module_names and m != "kick_ros"}


def _exec_depends() -> set[str]:
    root = ET.parse(ROOT / "package.xml").getroot()
    return {e.text.strip() for e in root.findall("exec_depend")}


def test_every_import_has_its_exec_depend():
    depends = _exec_depends()
    missing = sorted(m for m in _imports() - set(OPTIONAL)
                     if PYTHON_KEYS.get(m, m) not in depends)
    assert not missing, f"imported but not in package.xml's exec_depend: {missing}"


def test_python_keys_are_rosdep_keys():
    python = {d for d in _exec_depends() if d.startswith("python3-") or d.endswith("-pip")
              or d == "mcap-ros2-support"}
    known = set(PYTHON_KEYS.values()) | {"python3-msgpack"}   # msgpack: python-can's udp bus
    assert python <= known, python - known
    assert "python3-mcap" not in _exec_depends()
