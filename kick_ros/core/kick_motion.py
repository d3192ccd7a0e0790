"""The facts of one kick that say whether it is the paper's motion (JSON-ready).

Units: SI (s, m, m/s, N, rad, rad/s, N^2 m^2 s).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from .params import RobotParams
from .plan import KickPlan
from .simulate import simulate

__all__ = ["kick_motion"]


def kick_motion(plan: KickPlan, params: RobotParams | None = None, *, horizon: float = 0.2,
                samples_to_takeoff: int = 4000, last_contact: bool = False) -> dict[str, Any]:
    """The facts of a kick that say whether it is the paper's motion (one JSON-ready dict).

    Keys: ``takeoff``, ``takeoff_time`` (s), ``takeoff_velocity`` (m/s), ``G_y_at_0_2`` (m),
    ``J``, ``contact_start`` (s), ``peak_normal_force`` (N), ``max_dphi1`` (rad/s), and from a
    trajectory sampled exactly at take-off: ``ankle_angle_change`` = theta_1(t_to) -
    theta_1(0) (rad, theta_1 = phi_1 - phi_2, counter-clockwise positive),
    ``ankle_turns`` (that over 2 pi), ``phi1_change`` = phi_1(t_to) - phi_1(0) (rad),
    ``contact_throughout`` (the toe pressed on the wall at every sample of [0, t_to)),
    ``first_contact_after_0`` (s, first sample time of a contact after a free start; None).
    With ``last_contact`` the take-off is the last one within the horizon (repeated hits,
    :func:`kick_ros.core.simulate.simulate`) and ``n_contacts`` counts the contacts up to it.
    """
    base = simulate(plan, params, horizon=horizon, last_contact=last_contact)
    out: dict[str, Any] = base.to_json_dict()
    keep = ("takeoff", "takeoff_time", "takeoff_velocity", "G_y_at_0_2", "J", "contact_start",
            "peak_normal_force", "max_dphi1", "min_dphi1", "status")
    out = {k: out[k] for k in keep}
    out.update(ankle_angle_change=None, ankle_turns=None, phi1_change=None,
               contact_throughout=None)
    if not base.takeoff:
        return out
    t_to = float(base.takeoff_time)
    rate = samples_to_takeoff / t_to
    # sample a little past the take-off only (a take-off at 3 ms would otherwise mean 3e5
    # samples up to the horizon); the scalars above come from the run to the horizon
    full = simulate(plan, params, horizon=min(horizon, 1.05 * t_to + 1e-4), sample_rate_hz=rate)
    if last_contact:
        ic = full.trajectory.in_contact.astype(int)
        out["n_contacts"] = int(ic[0] + np.sum(np.diff(ic) == 1))
    tr = full.trajectory
    assert tr is not None
    i_to = int(np.argmin(np.abs(tr.t - t_to)))
    d_theta1 = float(tr.theta[i_to, 0] - tr.theta[0, 0])
    out.update(
        ankle_angle_change=d_theta1, ankle_turns=d_theta1 / (2.0 * math.pi),
        phi1_change=float(tr.phi[i_to, 0] - tr.phi[0, 0]),
        contact_throughout=bool(np.all(tr.in_contact[:i_to])),
        sample_at_takeoff=float(tr.t[i_to]))
    return out
