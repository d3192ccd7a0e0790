"""Figures of a recorded kick: planned against realised torques and joint angles, and
the torque budget used over time, with every fault marked where it happened.

"Planned" is the plan file's torques and its offline simulation when the source has a
plan (a run folder), else what ``/kick/plan`` carried (planned effort and predicted
positions). "Realised" is what reached the actuators (``/effort_controller/commands``)
and what the joints reported (``/joint_states``).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from kick_ros.contract import EFFORT_COMMANDS, JOINT_STATES, PLAN, TORQUE_REQUEST
from kick_ros.core.model import joint_from_absolute

from .data import KickData, Signal
from .style import JOINT_COLORS, JOINT_NAMES, mark_faults, mark_gaps, mark_time, new_figure
from .torques import kick_end

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["budget_curve", "figure_bag_torques", "figure_bag_angles", "figure_budget"]

_PLAN_STYLE = {"color": "k", "ls": "--", "lw": 1.0, "zorder": 5}  # above the realised lines


def budget_curve(commands: Signal) -> Signal:
    """int sum tau^2 dt (N^2 m^2 s) of commands held until the next one (zero-order hold,
    as an actuator applies them); the last one is held one median command period.

    Returns the integral at every command time and at the end of the last hold.
    """
    t = commands.t
    if len(t) == 0:
        return Signal(np.zeros(1), np.zeros(1))
    dt = np.diff(t)
    period = float(np.median(dt)) if dt.size else 0.0
    holds = np.append(dt, period)
    power = np.sum(np.square(commands.y), axis=1)
    J = np.concatenate([[0.0], np.cumsum(power * holds)])
    return Signal(np.append(t, t[-1] + period), J)


def _recording(kick: KickData):
    if kick.recording is None:
        raise ValueError(f"{kick.name}: no recording (bag) to plot")
    return kick.recording


def figure_bag_torques(kick: KickData) -> "Figure":
    """Planned vs requested vs applied torque, one row per joint; 800 x 820 px."""
    rec = _recording(kick)
    if rec.commands is None and rec.requests is None and rec.joint_effort is None:
        raise ValueError(f"{rec.path}: no torques recorded")
    t_end = kick_end(kick)
    fig = new_figure("bag_torques")
    axes = fig.subplots(3, 1, sharex=True)
    plan_t = np.linspace(0.0, t_end, 2001)
    for k, (ax, name, color) in enumerate(zip(axes, JOINT_NAMES, JOINT_COLORS)):
        if kick.plan is not None:
            ax.plot(plan_t, kick.plan.torque(plan_t)[:, k], label="plan", **_PLAN_STYLE)
        elif rec.plan_points is not None and np.isfinite(rec.plan_points.effort[:, k]).any():
            ax.plot(rec.plan_points.t, rec.plan_points.effort[:, k], label=f"{PLAN.name} effort",
                    **_PLAN_STYLE)
        requests = rec.requests.window(0.0, t_end) if rec.requests is not None else None
        commands = rec.commands.window(0.0, t_end) if rec.commands is not None else None
        if requests is not None:
            ax.step(requests.t, requests.y[:, k], where="post", color="0.55", lw=2.4,
                    alpha=0.6, label=TORQUE_REQUEST.name)
        if commands is not None:
            ax.step(commands.t, commands.y[:, k], where="post", color=color, lw=1.3,
                    label=EFFORT_COMMANDS.name)
        if rec.joint_effort is not None:
            eff = rec.joint_effort.broken_at_gaps().window(0.0, t_end)
            ax.plot(eff.t, eff.y[:, k], ls="none", marker=".", ms=2.5,
                    color="k", alpha=0.6, label=f"{JOINT_STATES.name} effort")
        mark_faults(ax, rec.faults, label=k == 0)
        if k == 0:
            mark_time(ax, rec.series.takeoff_time, "take-off", at="bottom")
        ax.axhline(0.0, color="0.3", lw=0.5)
        ax.set_ylabel(f"$\\tau_{k + 1}$ {name} (N m)")
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.set_xlim(0.0, t_end)
    axes[0].legend(loc="upper right", fontsize=7)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"Planned vs realised torques: {kick.name}", fontsize=10)
    fig.subplots_adjust(left=0.11, right=0.97, top=0.95, bottom=0.07, hspace=0.12)
    return fig


def figure_bag_angles(kick: KickData) -> "Figure":
    """Planned vs measured joint angles (rad) and rail position (m); 800 x 900 px."""
    rec = _recording(kick)
    if rec.joint_angles is None:
        raise ValueError(f"{rec.path}: no /joint_states recorded")
    t_end = kick_end(kick)
    fig = new_figure("bag_angles")
    axes = fig.subplots(4, 1, sharex=True)
    planned_t = planned = None
    source = ""
    if kick.predicted is not None and kick.predicted.posture is not None:
        post = kick.predicted.posture.window(0.0, t_end)
        theta, rail = joint_from_absolute(post.y)
        planned_t, planned, source = post.t, np.column_stack([theta, rail]), "plan (simulated)"
    elif rec.plan_points is not None and np.isfinite(rec.plan_points.positions).any():
        planned_t = rec.plan_points.t
        planned = np.column_stack([rec.plan_points.positions,
                                   np.full(len(planned_t), np.nan)])
        source = f"{PLAN.name} positions"
    names = [f"$\\theta_{k + 1}$ {n} (rad)" for k, n in enumerate(JOINT_NAMES)] + \
        ["rail $y_4$ (m)"]
    colors = list(JOINT_COLORS) + ["tab:purple"]
    for k, (ax, name, color) in enumerate(zip(axes, names, colors)):
        if planned is not None and np.isfinite(planned[:, k]).any():
            ax.plot(planned_t, planned[:, k], label=source, **_PLAN_STYLE)
        angles = rec.joint_angles.broken_at_gaps().window(0.0, t_end)
        mark_gaps(ax, rec.joint_angles.gaps())
        if np.isfinite(rec.joint_angles.y[:, k]).any():
            ax.plot(angles.t, angles.y[:, k], color=color, lw=1.4, label=JOINT_STATES.name)
        mark_faults(ax, rec.faults, label=k == 0)
        if k == 0:
            mark_time(ax, rec.series.takeoff_time, "take-off", at="bottom")
        ax.set_ylabel(name, fontsize=9)
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.set_xlim(0.0, t_end)
    axes[0].legend(loc="best", fontsize=7)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"Planned vs measured joint angles: {kick.name}", fontsize=10)
    fig.subplots_adjust(left=0.12, right=0.97, top=0.95, bottom=0.06, hspace=0.12)
    return fig


def figure_budget(kick: KickData) -> "Figure":
    """Torque budget used over time by the forwarded commands; 800 x 480 px."""
    rec = _recording(kick)
    if rec.commands is None:
        raise ValueError(f"{rec.path}: no /effort_controller/commands recorded")
    curve = budget_curve(rec.commands)
    fig = new_figure("budget")
    ax = fig.subplots()
    ax.plot(curve.t, curve.y, color="tab:blue", lw=1.6,
            label="$\\int \\sum \\tau^2 dt$ of /effort_controller/commands")
    if rec.budget_used is not None:
        ax.plot(rec.budget_used.t, rec.budget_used.y, ls="none", marker="o", ms=4.0,
                mfc="none", color="k", label="monitor's count (/diagnostics)")
    alpha = rec.diagnostic_float("alpha_n2m2s")
    limit = rec.diagnostic_float("budget_n2m2s")
    if alpha is not None:
        ax.axhline(alpha, color="tab:green", ls="--", lw=1.0, label=f"alpha = {alpha:.4g}")
    if limit is not None and (alpha is None or abs(limit - alpha) > 1e-12):
        ax.axhline(limit, color="tab:red", ls="--", lw=1.0, label=f"budget limit = {limit:.4g}")
    if kick.plan is not None:
        ax.axhline(kick.plan.J, color="0.4", ls=":", lw=1.0, label=f"plan J = {kick.plan.J:.4g}")
    mark_faults(ax, rec.faults)
    used = float(curve.y[-1])
    ax.set_title(f"Torque budget used: {kick.name} (total {used:.4g} N$^2$ m$^2$ s)",
                 fontsize=10)
    ax.set_xlim(0.0, max(float(curve.t[-1]), kick_end(kick)))
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("budget used (N$^2$ m$^2$ s)")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(loc="lower right", fontsize=8)
    fig.subplots_adjust(left=0.1, right=0.97, top=0.92, bottom=0.12)
    return fig
