"""An animated GIF of the kick, drawn by the same code as Fig. 6 (:mod:`.posture`).

Frames every ``frame_dt`` of kick time (default 2 ms, so 0.2 s makes 101 frames, played
at 20 frames/s: 25 times slower than real time), plus the instant of the peak contact
force, so a sub-millisecond impact is not skipped. The toe's contact force is drawn as an
arrow while the toe presses on the wall; the path of the centre of gravity so far is
dotted. Written with matplotlib's ``PillowWriter``.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from kick_ros.core.model import body_points
from kick_ros.core.params import RobotParams

from .contact import force_scale
from .data import KickSeries
from .posture import draw_posture, draw_wall, set_leg_limits, update_posture, whole_cog
from .style import DPI, new_figure

__all__ = ["animation_times", "write_animation", "animation_bytes"]

#: Length in m of the arrow drawn for the largest contact force of the kick.
_ARROW_M = 0.15


def animation_times(series: KickSeries, *, frame_dt: float = 0.002,
                    t_end: float | None = None) -> np.ndarray:
    """Frame times in s: every ``frame_dt`` from 0 to ``t_end`` (default: the last
    posture sample) and the time of the peak f_N; times inside a gap of a recording (no
    posture sample within 1.5 sample periods) are left out rather than made up."""
    if series.posture is None or len(series.posture) == 0:
        raise ValueError("animation: the series has no posture samples")
    if not frame_dt > 0.0:
        raise ValueError(f"frame_dt: must be > 0 s, got {frame_dt}")
    last = float(series.posture.t[-1])
    end = last if t_end is None else min(float(t_end), last)
    times = np.arange(0.0, end + 1e-12, frame_dt)
    f = series.normal_force
    if f is not None and len(f) and np.nanmax(f.y) > 0.0:
        tp = float(f.t[int(np.nanargmax(f.y))])
        if tp <= end:
            times = np.union1d(times, [tp])
    return np.array([t for t in times if series.posture.has_sample_near(float(t))])


def write_animation(series: KickSeries, params: RobotParams, path: str | os.PathLike[str], *,
                    frame_dt: float = 0.002, fps: float = 20.0, t_end: float | None = None,
                    title: str = "") -> Path:
    """Write the GIF of ``series`` to ``path`` (480 x 640 px frames); returns the path."""
    from matplotlib.animation import PillowWriter

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    times = animation_times(series, frame_dt=frame_dt, t_end=t_end)
    zs = series.posture.at(times)
    fig = new_figure("animation")
    ax = fig.subplots()
    fig.subplots_adjust(left=0.14, right=0.97, top=0.9, bottom=0.08)
    draw_wall(ax)
    set_leg_limits(ax, params, zs)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m), wall at y = 0")
    ax.grid(True, lw=0.3, alpha=0.5)
    if title:
        ax.set_title(title, fontsize=10)
    leg = draw_posture(ax, params, zs[0], color="tab:blue", lw=2.5)
    cogs = whole_cog(params, zs)
    (trail,) = ax.plot([], [], color="k", ls=":", lw=1.0)
    text = ax.text(0.03, 0.97, "", transform=ax.transAxes, ha="left", va="top", fontsize=9,
                   family="monospace")
    f = series.normal_force
    fmax = float(np.nanmax(f.y)) if f is not None and len(f) else 0.0
    scale, unit = force_scale(fmax)
    arrow = None
    tmp = path.with_name(path.name + ".tmp.gif")
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, str(tmp), dpi=DPI):
        for k, (t, z) in enumerate(zip(times, zs)):
            update_posture(leg, params, z)
            trail.set_data(cogs[:k + 1, 0], cogs[:k + 1, 1])
            fn = float(f.at(t)) if f is not None and len(f) else 0.0
            if arrow is not None:
                arrow.remove()
                arrow = None
            if fn > 0.0 and fmax > 0.0:
                toe = body_points(params, z)[0]
                arrow = ax.annotate("", xy=(toe[0], toe[1] + _ARROW_M * fn / fmax),
                                    xytext=(toe[0], toe[1]),
                                    arrowprops={"arrowstyle": "-|>", "color": "crimson",
                                                "lw": 2.0})
            text.set_text(f"t = {t * 1e3:7.2f} ms\nf_N = {fn * scale:7.3g} {unit}")
            writer.grab_frame()
    tmp.replace(path)
    return path


def animation_bytes(series: KickSeries, params: RobotParams, **options) -> bytes:
    """The GIF of :func:`write_animation` as bytes (for a self-contained page)."""
    with tempfile.TemporaryDirectory(prefix="kick_anim_") as tmpdir:
        out = write_animation(series, params, Path(tmpdir) / "kick.gif", **options)
        return out.read_bytes()
