"""Stored results of the posture and joint-load studies: one JSON file each, that
``kick plot`` redraws.

A record is a JSON mapping with ``kind`` (:data:`KINDS`), ``version``, the ``command`` that
made it and the study's own keys:

* ``joint_loads``: one kick's joint forces, ``series`` (t, |F| ankle/knee/hip, f_N) over the
  whole horizon, ``zoom`` (the same around the largest joint force, densely), ``peaks``
  (:meth:`kick_ros.core.joint_loads.PeakLoads.to_json_dict`), ``checks`` and ``kick``
  (take-off facts);
* ``posture``: ``points``, one mapping per kick with its ``group`` and the fields of
  :class:`kick_ros.core.leg_inertia.PostureAtImpact`.
* ``soft_toe``: ``points``, one mapping per optimised kick of a stiffness sweep: ``case``,
  ``motion`` (hit, pressed push, strike), ``seed``, ``K`` (N/m), ``c_HC`` (s/m),
  ``velocity`` (m/s), ``peak_f_N`` (N), ``contact_s``.
* ``repeated_hits``: one kick's contacts within a horizon, ``contacts`` (from_s, to_s,
  peak_f_N, dG_y_after), ``series`` (t, f_N, dG_y), ``legs`` (t, the five joint points (5, 2)
  at t = 0, at each contact start and at the last take-off), ``first_takeoff`` and
  ``last_takeoff`` (t, v).

Units: SI, as in the producing modules.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Mapping

from .errors import KickError
from .json_values import read_json

__all__ = ["KINDS", "StudyRecordError", "write_record", "read_record", "record_kind"]

KINDS = ("joint_loads", "posture", "soft_toe", "repeated_hits")
_VERSION = 1
_REQUIRED = {"joint_loads": ("series", "zoom", "peaks", "kick"), "posture": ("points",),
             "soft_toe": ("points",), "repeated_hits": ("series", "contacts", "legs")}


class StudyRecordError(KickError, ValueError):
    """A study record is unreadable, of an unknown kind, or lacks a key its kind needs."""


def _clean(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if hasattr(value, "tolist"):
        return _clean(value.tolist())
    return value


def write_record(path: str | os.PathLike[str], kind: str, payload: Mapping[str, Any], *,
                 command: str) -> Path:
    """Write a record atomically (non-finite numbers become null)."""
    if kind not in KINDS:
        raise StudyRecordError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"kind": kind, "version": _VERSION, "command": command, **_clean(dict(payload))}
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, separators=(",", ":")) + "\n", encoding="utf-8")
    tmp.replace(path)
    return path


def record_kind(path: str | os.PathLike[str]) -> str | None:
    """The kind of the study record at ``path``, or None if it is not one (any other file,
    a plan in JSON included)."""
    p = Path(path)
    if not (p.is_file() and p.suffix == ".json"):
        return None
    try:
        with p.open("r", encoding="utf-8") as fh:
            head = fh.read(64)
    except OSError:
        return None
    if not head.startswith('{"kind":'):
        return None
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    kind = doc.get("kind") if isinstance(doc, dict) else None
    return kind if kind in KINDS else None


def read_record(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The record at ``path``; :class:`StudyRecordError` (one line) when it is not a valid one."""
    p = Path(path)
    doc = read_json(p, StudyRecordError, "study record")
    if not isinstance(doc, dict) or doc.get("kind") not in KINDS:
        raise StudyRecordError(f"{p}: kind: expected one of {', '.join(KINDS)}")
    for key in _REQUIRED[doc["kind"]]:
        if key not in doc:
            raise StudyRecordError(f"{p}: {doc['kind']} record has no '{key}'")
    return doc
