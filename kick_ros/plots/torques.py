"""Joint torques against time (the paper's Fig. 7): ankle red, knee blue, hip green.

For a plan the simulated torques; for a bag the commands that reached the actuators
(``/effort_controller/commands``, a zero-order hold, drawn as steps); for a run both, the
plan's torques dashed.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np

from .data import Fault, KickData, KickSeries
from .style import JOINT_COLORS, JOINT_NAMES, kick_time_end, mark_faults, mark_time, new_figure

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["draw_torques", "torques_panel", "figure_torques", "kick_end"]


def kick_end(kick: KickData) -> float:
    """Right end of the time axis of ``kick``'s figures, s."""
    series = [s for s in (kick.predicted, kick.recording.series if kick.recording else None)
              if s is not None]
    ends = [float(sig.t[-1]) for s in series for sig in (s.torque, s.normal_force, s.posture)
            if sig is not None and len(sig)]
    return kick_time_end(t_f=kick.plan.t_f if kick.plan is not None else None,
                         events=[s.takeoff_time for s in series],
                         data_end=max(ends) if ends else None)


def draw_torques(ax: "Axes", series: KickSeries, *, t_end: float, ls: str = "-",
                 lw: float = 1.6, alpha: float = 1.0, suffix: str = "") -> None:
    """The three torques of ``series`` up to ``t_end`` (s)."""
    sig = series.torque
    if sig is None:
        return
    if series.label == "recorded" and not series.torque_is_step:
        sig = sig.broken_at_gaps()
    keep = sig.t <= t_end + 1e-12
    for k, (name, color) in enumerate(zip(JOINT_NAMES, JOINT_COLORS)):
        label = f"$\\tau_{k + 1}$ {name}{suffix}"
        if series.torque_is_step:
            ax.step(sig.t[keep], sig.y[keep, k], where="post", color=color, ls=ls, lw=lw,
                    alpha=alpha, label=label)
        else:
            ax.plot(sig.t[keep], sig.y[keep, k], color=color, ls=ls, lw=lw, alpha=alpha,
                    label=label)


def torques_panel(ax: "Axes", main: KickSeries, *, t_end: float,
                  reference: KickSeries | None = None, t_f: float | None = None,
                  faults: Sequence[Fault] = ()) -> None:
    """Fig. 7 on one axes; ``reference`` (the plan's prediction) dashed and thin."""
    if reference is not None:
        draw_torques(ax, reference, t_end=t_end, ls="--", lw=1.0, alpha=0.8,
                     suffix=f" ({reference.label})")
    draw_torques(ax, main, t_end=t_end, suffix=f" ({main.label})" if reference else "")
    ax.axhline(0.0, color="0.3", lw=0.6)
    mark_time(ax, t_f, "$t_f$")
    mark_time(ax, main.takeoff_time, "take-off", at="bottom")
    mark_faults(ax, faults)
    ax.set_xlim(0.0, t_end)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("torque (N m)")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(loc="best", fontsize=8, ncol=2 if reference is not None else 1)


def figure_torques(kick: KickData) -> "Figure":
    """Fig. 7 of ``kick``; 800 x 500 px. Raises ValueError if no torques are known."""
    main = kick.main_series
    reference = kick.predicted if kick.recording is not None else None
    if main is None or main.torque is None:
        if reference is None or reference.torque is None:
            raise ValueError(f"{kick.name}: no torques to plot")
        main, reference = reference, None
    fig = new_figure("torques")
    ax = fig.subplots()
    torques_panel(ax, main, t_end=kick_end(kick), reference=reference,
                  t_f=kick.plan.t_f if kick.plan is not None else None, faults=kick.faults)
    peak = np.nanmax(np.abs(main.torque.y)) if len(main.torque) else float("nan")
    ax.set_title(f"Joint torques: {kick.name} (peak |tau| {peak:.3g} N m)", fontsize=10)
    fig.subplots_adjust(left=0.1, right=0.97, top=0.92, bottom=0.11)
    return fig
