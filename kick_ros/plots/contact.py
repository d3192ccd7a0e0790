"""Normal contact force against time (the paper's Fig. 8), the impact resolved.

Top panel: f_N over the kick. Bottom panel: the contact zoomed, time in ms. An impact
lasts well under a millisecond, so a plan is simulated a second time densely over it
(:func:`kick_ros.plots.sources.simulate_series`); a long push contact is zoomed on its
peak. Recorded samples (1 kHz on ``/toe_force/wrench``) are drawn as dots, so what a
sensor at that rate sees of an impact is plain.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .data import KickData, KickSeries, Signal
from .style import mark_faults, mark_gaps, mark_time, new_figure
from .torques import kick_end

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["zoom_window", "figure_normal_force", "force_scale"]

_SIM_COLOR = "k"
_REC_COLOR = "tab:orange"


def force_scale(peak: float) -> tuple[float, str]:
    """Factor and unit for forces of this size: kN above 2 kN, else N."""
    return (1e-3, "kN") if peak > 2000.0 else (1.0, "N")


def zoom_window(predicted: KickSeries | None, recorded: KickSeries | None
                ) -> tuple[float, float] | None:
    """Time window (s) of the zoom panel, None without any contact.

    The prediction's dense impact samples if any, widened to hold the recorded contact
    samples (and one sample either side) when that keeps the window within 5 ms; without a
    prediction, the recorded peak +- 3 samples.
    """
    window = None
    if predicted is not None and predicted.impact is not None and len(predicted.impact) > 1:
        window = (float(predicted.impact.t[0]), float(predicted.impact.t[-1]))
    rec_window = None
    if recorded is not None and recorded.normal_force is not None:
        f = recorded.normal_force
        if len(f) and np.nanmax(f.y) > 0.0:
            k = int(np.nanargmax(f.y))
            lo, hi = k, k
            while lo > 0 and f.y[lo - 1] > 0.0:
                lo -= 1
            while hi < len(f) - 1 and f.y[hi + 1] > 0.0:
                hi += 1
            rec_window = (float(f.t[max(0, lo - 1)]), float(f.t[min(len(f) - 1, hi + 1)]))
            if window is None:
                lo, hi = max(0, k - 3), min(len(f) - 1, k + 3)
                return float(f.t[lo]), float(f.t[hi])
    if window is not None and rec_window is not None:
        union = (min(window[0], rec_window[0]), max(window[1], rec_window[1]))
        if union[1] - union[0] <= 5e-3:
            window = union
    return window


def _draw(ax: "Axes", sig: Signal, *, scale: float, tscale: float, recorded: bool,
          label: str) -> None:
    if recorded:
        sig = sig.broken_at_gaps()
        ax.plot(sig.t * tscale, sig.y * scale, color=_REC_COLOR, lw=0.8, marker="o", ms=3.0,
                label=label, zorder=4)
    else:
        ax.plot(sig.t * tscale, sig.y * scale, color=_SIM_COLOR, lw=1.2, label=label, zorder=3)


def figure_normal_force(kick: KickData) -> "Figure":
    """Fig. 8 of ``kick``; 800 x 720 px. Raises ValueError if no f_N is known."""
    predicted = kick.predicted
    recorded = kick.recording.series if kick.recording is not None else None
    if recorded is not None and recorded.normal_force is None:
        recorded = None
    if predicted is None and recorded is None:
        raise ValueError(f"{kick.name}: no normal force to plot")
    peaks = [float(np.nanmax(s.normal_force.y)) for s in (predicted, recorded)
             if s is not None and s.normal_force is not None and len(s.normal_force)]
    scale, unit = force_scale(max(peaks, default=0.0))
    t_end = kick_end(kick)
    fig = new_figure("normal_force")
    ax, zax = fig.subplots(2, 1, gridspec_kw={"height_ratios": [1.0, 1.0], "hspace": 0.38})
    series = [(s, s is recorded) for s in (predicted, recorded) if s is not None]
    for s, rec in series:
        sig = s.normal_force.window(0.0, t_end)
        _draw(ax, sig, scale=scale, tscale=1.0, recorded=rec, label=s.label)
    main = recorded if recorded is not None else predicted
    if recorded is not None:
        mark_gaps(ax, recorded.normal_force.gaps())
    mark_time(ax, main.takeoff_time, "take-off", at="bottom")
    mark_faults(ax, kick.faults)
    ax.set_xlim(0.0, t_end)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"$f_N$ ({unit})")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(loc="upper left", fontsize=8)
    title = f"Normal contact force: {kick.name}"
    if kick.result is not None and kick.result.takeoff:
        title += f" (peak {kick.result.peak_normal_force * scale:.4g} {unit})"
    ax.set_title(title, fontsize=10)

    window = zoom_window(predicted, recorded)
    if window is None:
        zax.text(0.5, 0.5, "no contact after t = 0", ha="center", va="center",
                 transform=zax.transAxes)
        zax.set_axis_off()
    else:
        w0, w1 = window
        ax.axvspan(w0, w1, color="0.85", zorder=0)
        for s, rec in series:
            sig = s.impact if (not rec and s.impact is not None) else s.normal_force
            inside = sig.window(w0, w1)
            if len(inside):
                _draw(zax, inside, scale=scale, tscale=1e3, recorded=rec,
                      label=f"{s.label} ({len(inside)} samples)")
        notes = []
        for s, rec in series:
            cw = s.contact_window
            if cw is None:
                continue
            if rec:
                n_in = int(np.sum(s.normal_force.window(*cw).y > 0.0))
                notes.append(f"recorded: {n_in} sample(s) in contact")
            else:
                notes.append(f"{s.label}: contact lasts {(cw[1] - cw[0]) * 1e3:.3g} ms")
            if not (w0 <= cw[1] <= w1 + 1e-12):
                continue
            color = _REC_COLOR if rec else "0.3"
            zax.axvline(cw[1] * 1e3, color=color, ls=":", lw=1.0)
            zax.annotate(f"take-off ({s.label}) {cw[1] * 1e3:.3f} ms", xy=(cw[1] * 1e3, 0.97),
                         xycoords=("data", "axes fraction"), ha="right", va="top",
                         fontsize=7, color=color, rotation=90)
        long_contact = main.contact_window is not None and \
            main.contact_window[1] - main.contact_window[0] > w1 - w0 + 1e-9
        if long_contact:
            notes.insert(0, "around the peak")
        mark_faults(zax, [f for f in kick.faults if w0 <= f.t <= w1], time_scale=1e3)
        zax.set_xlim(w0 * 1e3, w1 * 1e3)
        zax.set_xlabel("time (ms)")
        zax.set_ylabel(f"$f_N$ ({unit})")
        zax.grid(True, lw=0.3, alpha=0.5)
        zax.legend(loc="best", fontsize=8)
        zax.set_title("contact zoomed" + (": " + "; ".join(notes) if notes else ""), fontsize=9)
    fig.subplots_adjust(left=0.1, right=0.97, top=0.94, bottom=0.08)
    return fig
