"""The leg's posture over the kick (the paper's Fig. 6) and the drawing code it shares
with the animation.

Drawn in the inertial frame of shared/design/model.md, in metres and with equal axis
scales: the wall is the line y = 0 (hatched below), the leg lives in y >= 0, the torso
slides on the rail x = 0. Each posture is one polyline through the joint points of
:func:`kick_ros.core.model.body_points` (toe O_1, ankle O_2, knee O_3, hip O_4, torso end
P_4), so its segments are the foot, lower leg, thigh and torso at their true lengths; the
whole-leg centre of gravity is a black dot, as in the paper.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np

from kick_ros.core.model import body_cogs, body_points
from kick_ros.core.params import RobotParams

from .data import KickSeries, Signal
from .style import new_figure

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

__all__ = ["POSTURE_TIMES", "PostureArtists", "whole_cog", "draw_posture", "update_posture",
           "draw_wall", "postures_at", "posture_panel", "figure_posture", "set_leg_limits"]

#: The paper's instants: every 0.02 s from 0 to 0.1 s, and 0.2 s.
POSTURE_TIMES = (0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.2)
_COLORMAP = "viridis"


def whole_cog(params: RobotParams, z: np.ndarray) -> np.ndarray:
    """Centre of gravity of the whole leg (x, y) in m for z = [y4, phi1, phi2, phi3]."""
    cogs = body_cogs(params, z)
    m = params.m
    return np.tensordot(m, cogs, axes=([0], [-2])) / m.sum()


@dataclass
class PostureArtists:
    """The matplotlib artists of one drawn posture.

    Attributes:
        links: polyline through toe, ankle, knee, hip and torso end (data coordinates, m).
        cog: one black marker at the whole-leg centre of gravity.
    """

    links: "Line2D"
    cog: "Line2D"


def draw_posture(ax: "Axes", params: RobotParams, z: np.ndarray, *, color: str = "k",
                 lw: float = 2.0, ls: str = "-", alpha: float = 1.0, label: str | None = None,
                 cog: bool = True, zorder: float = 3.0) -> PostureArtists:
    """Draw the leg at z = [y4, phi1, phi2, phi3] (m, rad) on ``ax``."""
    pts = body_points(params, z)
    (links,) = ax.plot(pts[:, 0], pts[:, 1], color=color, lw=lw, ls=ls, alpha=alpha,
                       marker="o", ms=3.0, solid_capstyle="round", label=label, zorder=zorder)
    g = whole_cog(params, z)
    (dot,) = ax.plot([g[0]], [g[1]], ls="none", marker="o", ms=5.0, color="k",
                     alpha=alpha if cog else 0.0, zorder=zorder + 0.5)
    return PostureArtists(links=links, cog=dot)


def update_posture(artists: PostureArtists, params: RobotParams, z: np.ndarray) -> None:
    """Move already drawn artists to the posture z (for animation frames)."""
    pts = body_points(params, z)
    artists.links.set_data(pts[:, 0], pts[:, 1])
    g = whole_cog(params, z)
    artists.cog.set_data([g[0]], [g[1]])


def draw_wall(ax: "Axes") -> None:
    """The wall y = 0: a thick line with hatching on the wall's side (y < 0)."""
    ax.axhline(0.0, color="k", lw=2.5, zorder=2)
    ax.axhspan(-10.0, 0.0, facecolor="0.9", edgecolor="0.5", hatch="///", lw=0.0, zorder=1)
    ax.axvline(0.0, color="0.6", lw=0.8, ls=(0, (4, 4)), zorder=0)  # the torso's rail


def postures_at(posture: Signal, times: Sequence[float]) -> tuple[list[float], np.ndarray]:
    """z at each of ``times`` that lies within the samples and has a sample within 1.5
    sample periods (linear interpolation; a time inside a gap of the recording is left
    out rather than bridged)."""
    tol = 1e-9
    keep = [float(t) for t in times if posture.t[0] - tol <= t <= posture.t[-1] + tol
            and posture.has_sample_near(float(t))]
    if not keep:
        return [], np.zeros((0, 4))
    return keep, posture.at(np.clip(keep, posture.t[0], posture.t[-1]))


def set_leg_limits(ax: "Axes", params: RobotParams, zs: np.ndarray, *,
                   margin: float = 0.06) -> None:
    """Axis limits holding every posture of ``zs`` (n, 4) and the wall, at equal scales.

    The shorter range is widened to the axes' shape (call after the figure's layout is
    set), so metres on x and y are the same length on screen.
    """
    pts = body_points(params, np.atleast_2d(zs)).reshape(-1, 2)
    x0, x1 = min(pts[:, 0].min(), 0.0) - margin, max(pts[:, 0].max(), 0.0) + margin
    y0, y1 = -margin, pts[:, 1].max() + margin
    fig = ax.figure
    box = ax.get_position()
    w_px = box.width * fig.get_figwidth()
    h_px = box.height * fig.get_figheight()
    want = h_px / w_px  # data height per data width that fills the box
    if (y1 - y0) / (x1 - x0) < want:
        extra = want * (x1 - x0) - (y1 - y0)
        y1 += extra  # grow upward: keep the wall at the bottom
    else:
        extra = (y1 - y0) / want - (x1 - x0)
        x0, x1 = x0 - extra / 2, x1 + extra / 2
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")


def posture_panel(ax: "Axes", params: RobotParams, series: KickSeries, *,
                  times: Sequence[float] = POSTURE_TIMES, ghost: KickSeries | None = None,
                  title: str | None = None, view: np.ndarray | None = None
                  ) -> list[PostureArtists]:
    """Fig. 6 on one axes: ``series`` at ``times``, ``ghost`` (e.g. the prediction) faint.

    ``view``: postures (n, 4) the axis limits must hold (default: the drawn ones); panels
    side by side share one view so that they share one scale.
    Returns the artists of ``series``' postures in time order (one per drawn time).
    """
    import matplotlib

    if series.posture is None:
        raise ValueError("posture_panel: the series has no posture samples")
    draw_wall(ax)
    shown, zs = postures_at(series.posture, times)
    cmap = matplotlib.colormaps[_COLORMAP]
    colors = [cmap(0.9 * k / max(1, len(times) - 1)) for k in range(len(times))]
    all_z = [zs]
    if ghost is not None and ghost.posture is not None:
        gshown, gzs = postures_at(ghost.posture, times)
        for k, z in enumerate(gzs):
            draw_posture(ax, params, z, color="0.55", lw=1.2, ls="--", alpha=0.8, cog=False,
                         label=f"{ghost.label}" if k == 0 else None, zorder=2.5)
        all_z.append(gzs)
    artists = []
    for t, z in zip(shown, zs):
        color = colors[list(times).index(t)] if t in times else "k"
        artists.append(draw_posture(ax, params, z, color=color, label=f"t = {t:.2f} s"))
    if len(shown):
        ax.plot([], [], ls="none", marker="o", ms=5.0, color="k", label="centre of gravity")
    set_leg_limits(ax, params, view if view is not None else np.concatenate(all_z))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m), wall at y = 0")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.85)
    if title:
        ax.set_title(title, fontsize=10)
    return artists


def figure_posture(panels: Sequence[tuple[str, KickSeries, KickSeries | None]],
                   params: RobotParams, *, times: Sequence[float] = POSTURE_TIMES) -> "Figure":
    """Fig. 6 with one panel per ``(title, series, ghost)``; 520 x 760 px per panel."""
    fig = new_figure("posture", panels=len(panels))
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    fig.subplots_adjust(left=0.14 / len(panels) + 0.02, right=0.97, top=0.91, bottom=0.08,
                        wspace=0.32)
    drawn = [postures_at(s.posture, times)[1] for _, main, ghost in panels
             for s in (main, ghost) if s is not None and s.posture is not None]
    view = np.concatenate(drawn) if drawn else None
    for ax, (title, series, ghost) in zip(axes, panels):
        posture_panel(ax, params, series, times=times, ghost=ghost, title=title, view=view)
    fig.suptitle("Position and posture (black dots: centre of gravity)", fontsize=11)
    return fig
