"""How finely the leg's motion is seen through the motors' replies.

A reply carries each joint rate in a 12-bit field over ``[-v_max, v_max]`` of the motor
(then divided by the gear ratio), so the COG rate dG_y/dt computed from the replies is
known only to within one code step of each joint times that joint's lever on G_y. In free
flight dG_y/dt is constant (the rail carries no y force), so the take-off detector's
"momentum change over an interval" rule must not count a change smaller than that: with
the simulator's threshold (1e-5 N s) a quantised Case 1 kick "takes off" at a few mm/s
the moment it starts.
"""
from __future__ import annotations

from ..core.params import RobotParams
from .motors import HardwareConfig
from .sensors import RAIL_UNIT_M

__all__ = ["cog_velocity_resolution_mps", "monitor_parameters", "takeoff_impulse_threshold_ns"]


def cog_velocity_resolution_mps(config: HardwareConfig,
                                params: RobotParams | None = None) -> float:
    """Largest error of dG_y/dt (m/s) computed from the replies: one rate code step of
    every joint (2 v_max / 4095 / gear ratio, rad/s) times its lever (the mass it moves
    times its distance to the toe, over the total mass; a bound), plus the rail's."""
    p = params or RobotParams()
    m, length, total = p.masses_kg, p.lengths_m, sum(p.masses_kg)
    bound = RAIL_UNIT_M  # the rail encoder's frame: 1 um/s per count
    for i, joint in enumerate(("ankle", "knee", "hip")):
        motor = config.motor(joint)
        step = 2.0 * motor.ranges.v_max / 4095.0 / motor.gear_ratio
        bound += step * sum(m[: i + 1]) * sum(length[: i + 1]) / total
    return bound


def takeoff_impulse_threshold_ns(config: HardwareConfig,
                                 params: RobotParams | None = None) -> float:
    """The take-off detector's least momentum change (N s) for the leg seen through these
    motors: the total mass times :func:`cog_velocity_resolution_mps`."""
    p = params or RobotParams()
    return sum(p.masses_kg) * cog_velocity_resolution_mps(config, p)


def monitor_parameters(config: HardwareConfig,
                       params: RobotParams | None = None) -> dict[str, float | bool]:
    """The monitor's take-off parameters for a leg seen through these motors (every entry
    point that runs the monitor against motor drivers passes them: ``kick run --hardware``,
    ``hardware.launch.py``): the impulse threshold of :func:`takeoff_impulse_threshold_ns`,
    and ``takeoff_force_may_lag`` (the force sensor is not sampled with the motors).

    With the simulator's settings instead, a force one period older than the replies reads
    f_N = 0 beside the first rate code step of a push, and the report "takes off" at a few
    mm/s the moment the kick starts; an impact's momentum arriving beside a force still
    reading 0 is taken off mid-impact (test/test_quantised_takeoff.py)."""
    return {"takeoff_impulse_threshold_ns": takeoff_impulse_threshold_ns(config, params),
            "takeoff_force_may_lag": True}
