"""What the emulated drivers applied, period by period, against the plan (no rclpy).

The hardware counterpart of :func:`kick_ros.cli.realtime.applied_against_plan`: there the
simulator's recorded efforts are compared with the plan's held command of each period; here
the emulated rig's own record (:meth:`kick_ros.hardware.rig.EmulatedRig.summary`,
``applied_torques``: each change of the joint torques with the kick time it took effect,
kick time 0 being the first non-zero command) is compared with the plan's held command of
each period **as the drivers decode it** (clamped to the motor's limit, through the 12-bit
feed-forward field and back), so that a period counts as on time only if the very codes of
the plan reached the drivers in it. Each period is read at its middle, which the drivers'
per-motor frames and the bus's jitter (well under half a period) do not move across.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ..core.plan import KickPlan
from .motors import HardwareConfig
from .protocol import decode_command, encode_command

__all__ = ["applied_at_rig", "driver_torques"]


def driver_torques(tau: Sequence[float], config: HardwareConfig) -> tuple[float, ...]:
    """Joint torques ``[ankle, knee, hip]`` (N m) as the drivers apply them when the bridge
    sends ``tau``: clamped, encoded in the command's t_ff field, decoded."""
    out = []
    for m, t in zip(config.motors, tau):
        data = encode_command(p_des=0.0, v_des=0.0, kp=0.0, kd=0.0,
                              t_ff=m.motor_torque(m.clamp(float(t))), ranges=m.ranges)
        out.append(m.joint_torque(decode_command(data, m.ranges).t_ff))
    return tuple(out)


def applied_at_rig(applied_torques: Sequence[Sequence[float]], plan: KickPlan,
                   config: HardwareConfig, *, rate_hz: float,
                   tolerance_nm: float = 1e-9) -> dict[str, Any]:
    """Periods on time, one or two periods late or early, and missing or wrong (the keys of
    ``applied_against_plan``), plus the largest difference, N m.

    Args:
        applied_torques: the rig's ``[t_kick_s, tau_ankle, tau_knee, tau_hip]`` changes.
        plan: the plan that ran; config: the motors (their ranges and limits).
        rate_hz: the control rate.
        tolerance_nm: equality of decoded torques (they are the same codes or not).
    """
    from ..core.zoh import period_mean_torques, stream_periods

    n = stream_periods(plan, rate_hz)
    want = [driver_torques(t, config) for t in period_mean_torques(plan, rate_hz, n + 2)]
    rows = np.asarray(applied_torques, dtype=float).reshape(-1, 4)
    zero = driver_torques((0.0, 0.0, 0.0), config)
    on_time = shifted = missing = 0
    worst = 0.0
    for k in range(n + 1):                 # every torque period, and the first zero one
        t_mid = (k + 0.5) / rate_hz
        i = int(np.searchsorted(rows[:, 0], t_mid, side="right")) - 1
        # before the first change the drivers hold the zero command
        got = np.asarray(zero if i < 0 else rows[i, 1:])
        err = float(np.max(np.abs(got - np.asarray(want[k]))))
        worst = max(worst, err)
        if err <= tolerance_nm:
            on_time += 1
        elif any(0 <= k + d < n + 2 and
                 float(np.max(np.abs(got - np.asarray(want[k + d])))) <= tolerance_nm
                 for d in (-2, -1, 1, 2)):
            shifted += 1
        else:
            missing += 1
    return {"periods": n + 1, "on_time": on_time, "late_or_early": shifted,
            "missing_or_wrong": missing, "max_error_nm": worst,
            "source": "the emulated drivers' decoded commands"}
