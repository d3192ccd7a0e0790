"""Checking and clamping one torque request ``[tau_ankle, tau_knee, tau_hip]`` (N m).

The wire type is ``std_msgs/Float64MultiArray``; the node hands over ``data``, the
``layout.dim`` entries as ``(label, size, stride)`` and ``layout.data_offset``. A layout
may be left empty (the usual way of commanding a ros2_control group controller); if it is
given it must describe exactly the 3 values: ``data_offset == 0``, the sizes multiply to 3
and each stride is 0 (unset) or the product of the sizes from that dimension on.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from .faults import Reason
from .limits import JOINTS

__all__ = ["CommandCheck", "check_torque_request", "clamp_command"]


@dataclass(frozen=True)
class CommandCheck:
    """Result of :func:`check_torque_request`.

    Attributes:
        reason: None when the request is usable, else why not.
        detail: one line with the particulars (empty when usable).
        values: the 3 torques as floats (N m) when usable, else None.
    """

    reason: Reason | None
    detail: str = ""
    values: tuple[float, float, float] | None = None

    @property
    def ok(self) -> bool:
        """True when the request may be clamped and forwarded."""
        return self.reason is None


def check_torque_request(data: Sequence[float], dims: Sequence[tuple[str, int, int]] = (),
                         data_offset: int = 0) -> CommandCheck:
    """Validate a torque request: length 3, finite values, consistent layout if given."""
    n = len(data)
    if n != len(JOINTS):
        return CommandCheck(Reason.WRONG_LENGTH, f"got {n} values, expected 3 "
                                                 f"({', '.join(JOINTS)})")
    values = tuple(float(v) for v in data)
    for name, v in zip(JOINTS, values):
        if not math.isfinite(v):
            return CommandCheck(Reason.NON_FINITE, f"tau_{name} = {v}")
    if data_offset != 0:
        return CommandCheck(Reason.BAD_LAYOUT, f"layout.data_offset = {data_offset}, expected 0")
    if dims:
        sizes = [int(size) for _, size, _ in dims]
        total = math.prod(sizes)
        if total != n:
            return CommandCheck(Reason.BAD_LAYOUT,
                                f"layout.dim sizes {sizes} describe {total} values, data has {n}")
        for i, (label, _, stride) in enumerate(dims):
            expected = math.prod(sizes[i:])
            if int(stride) not in (0, expected):
                return CommandCheck(Reason.BAD_LAYOUT, f"layout.dim[{i}] ({label!r}) stride "
                                                       f"{stride}, expected {expected} or 0")
    return CommandCheck(None, "", values)  # type: ignore[arg-type]


def clamp_command(values: Sequence[float], limits: Sequence[float]
                  ) -> tuple[tuple[float, float, float], int]:
    """Clamp each torque to ``[-limit_i, limit_i]`` (N m); return it and how many were cut."""
    out = []
    cut = 0
    for v, lim in zip(values, limits):
        if v > lim:
            out.append(float(lim))
            cut += 1
        elif v < -lim:
            out.append(-float(lim))
            cut += 1
        else:
            out.append(float(v))
    return (out[0], out[1], out[2]), cut
