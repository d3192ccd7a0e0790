"""A small YAML emitter in the block style of yaml-cpp (what rosbag2 writes).

rosbag2 writes ``metadata.yaml`` and the MCAP channel QoS strings with yaml-cpp:
two-space indentation, block mappings and sequences, plain scalars where they are
unambiguous, ``""`` for the empty string and ``~`` for null. This emitter produces
that shape from plain Python values (dict, list, str, int, bool, None) so that the
files look like those of ``ros2 bag record``; every reader parses them as YAML anyway.
"""
from __future__ import annotations

import json
import re
from typing import Any

__all__ = ["dump_yaml"]

_PLAIN = re.compile(r"^[A-Za-z_/.][A-Za-z0-9_/.\-]*$")
_RESERVED = {"true", "false", "yes", "no", "on", "off", "null", "~", "y", "n"}


def _scalar(value: Any) -> str:
    if value is None:
        return "~"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        if _PLAIN.match(value) and value.lower() not in _RESERVED:
            return value
        return json.dumps(value)  # a double-quoted YAML scalar is a JSON string
    raise TypeError(f"dump_yaml: unsupported value of type {type(value).__name__}")


def _is_block(value: Any) -> bool:
    return isinstance(value, (dict, list)) and len(value) > 0


def _emit(value: Any, indent: int, out: list[str]) -> None:
    pad = " " * indent
    if isinstance(value, dict):
        for key, item in value.items():
            if _is_block(item):
                out.append(f"{pad}{key}:")
                _emit(item, indent + 2, out)
            elif isinstance(item, dict):
                out.append(f"{pad}{key}: {{}}")
            elif isinstance(item, list):
                out.append(f"{pad}{key}: []")
            else:
                out.append(f"{pad}{key}: {_scalar(item)}")
    elif isinstance(value, list):
        for item in value:
            if isinstance(item, dict) and item:
                sub: list[str] = []
                _emit(item, indent + 2, sub)
                first = sub[0][indent + 2:]
                out.append(f"{pad}- {first}")
                out.extend(sub[1:])
            elif _is_block(item):
                out.append(f"{pad}-")
                _emit(item, indent + 2, out)
            else:
                out.append(f"{pad}- {_scalar(item)}")
    else:
        out.append(f"{pad}{_scalar(value)}")


def dump_yaml(value: Any, *, indent: int = 0) -> str:
    """Return ``value`` as block-style YAML text without a trailing newline.

    Args:
        value: nested dict/list of str, int, bool, float or None.
        indent: number of spaces before every line.
    """
    if isinstance(value, (dict, list)) and not value:
        return " " * indent + ("{}" if isinstance(value, dict) else "[]")
    out: list[str] = []
    _emit(value, indent, out)
    return "\n".join(out)
