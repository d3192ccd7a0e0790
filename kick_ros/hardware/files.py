"""Where the package's shared files are: the installed ``share/kick_ros`` (colcon, found
through the ament index) or the source tree (an editable install, tests)."""
from __future__ import annotations

from pathlib import Path

__all__ = ["package_file"]


def package_file(relative: str) -> Path:
    """``share/kick_ros/<relative>`` when installed so, else ``<source tree>/<relative>``."""
    try:
        from ament_index_python.packages import get_package_share_directory

        path = Path(get_package_share_directory("kick_ros")) / relative
        if path.is_file():
            return path
    except Exception:  # no ament index (pip install, a source checkout)
        pass
    return Path(__file__).resolve().parents[2] / relative
